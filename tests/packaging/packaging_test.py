#!/usr/bin/env python3
"""The two ways of installing the Python module, as a user does them (label packaging).

  packaging_test.py pip SOURCE_DIR WORK_DIR VERSION
      copies the source tree (git's files, or the tree without build folders) to WORK_DIR/src,
      makes a venv WORK_DIR/venv and runs `pip install --no-build-isolation WORK_DIR/src` in it
      (offline: PIP_NO_INDEX), which compiles the module (setup.py -> CMake) in WORK_DIR/src/build
      (RKHS_CMAKE_BUILD_DIR): the copy's build folder where the test build's is in its tree, so
      that with ccache (scripts/build-env.sh: CCACHE_BASEDIR the source folder) every compilation
      is the test build's, a cache hit. Then, in the venv:
      importlib.metadata.version("rkhs") == rkhs.__version__ == VERSION, CartPole resets and
      steps, the installed package has py.typed and a _rkhs.pyi that parses.
  packaging_test.py install BUILD_DIR WORK_DIR VERSION PYTHON_INSTALL_DIR
      `cmake --install BUILD_DIR --prefix WORK_DIR/prefix`; prefix/bin/rkhs --help runs, and
      PYTHONPATH=prefix/PYTHON_INSTALL_DIR imports rkhs from there with the same checks (less
      the distribution metadata, which only pip writes); for Debian's python3, prefix /usr/local
      with PYTHON_INSTALL_DIR is on its sys.path.

The venv is made with --system-site-packages: NumPy (the module's one dependency) and wheel
(setuptools 66's bdist_wheel) come from Debian's python3-numpy and python3-wheel; pip and
setuptools are the venv's own (ensurepip, offline). Exit 77 (skipped) when a Debian tool the test
needs is missing: python3-venv, python3-wheel, cmake.
"""
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

SKIP = 77

# Runs in the target interpreter: argv[1] the version, argv[2] the folder rkhs must come from,
# argv[3] "1" when the distribution metadata must be there too.
CHECK = r"""
import ast, importlib.metadata, pathlib, sys
import rkhs
version, where, dist = sys.argv[1], pathlib.Path(sys.argv[2]).resolve(), sys.argv[3] == "1"
package = pathlib.Path(rkhs.__file__).resolve().parent
assert package.parent == where, f"rkhs imported from {package}, not from {where}"
assert rkhs.__version__ == version, (rkhs.__version__, version)
if dist:
    assert importlib.metadata.version("rkhs") == version, importlib.metadata.version("rkhs")
env = rkhs.make("cartpole")
obs, info = env.reset(seed=0)
obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
assert obs.shape == (4,) and reward == 1.0 and not terminated, (obs, reward, terminated)
assert (package / "py.typed").is_file(), "no py.typed"
stub = ast.parse((package / "_rkhs.pyi").read_text())
names = {n.name for n in stub.body if isinstance(n, (ast.ClassDef, ast.FunctionDef))}
assert "make" in names and "Env" in names, sorted(names)
print(f"rkhs {version} from {package}: import, metadata, CartPole step, py.typed, stub: ok")
"""


def run(cmd, **kwargs):
    print("+", " ".join("<check script>" if "\n" in str(c) else str(c) for c in cmd), flush=True)
    start = time.monotonic()
    subprocess.run([str(c) for c in cmd], check=True, **kwargs)
    print(f"  ({time.monotonic() - start:.1f} s)", flush=True)


def clean_env():
    env = dict(os.environ)
    # pip as configured by nobody (no pip.conf, no PIP_* of this machine), offline.
    for var in [v for v in env if v.startswith("PIP_")] + ["PYTHONPATH", "PYTHONHOME",
                                                            "VIRTUAL_ENV"]:
        env.pop(var, None)
    env.update(PIP_CONFIG_FILE=os.devnull, PIP_NO_INDEX="1", PIP_DISABLE_PIP_VERSION_CHECK="1",
               OMP_WAIT_POLICY="passive")
    return env


def ccache_stats(env):
    """ccache's counters when the build uses it (CMAKE_CXX_COMPILER_LAUNCHER=ccache), else None."""
    if env.get("CMAKE_CXX_COMPILER_LAUNCHER") != "ccache" or not shutil.which("ccache"):
        return None
    p = subprocess.run(["ccache", "--print-stats"], env=env, capture_output=True, text=True)
    stats = {}
    for line in p.stdout.splitlines():
        key, _, value = line.partition("\t")
        if value.strip().isdigit():
            stats[key] = int(value)
    return stats if p.returncode == 0 else None


def skip(message):
    print(f"SKIP: {message}")
    sys.exit(SKIP)


def copy_source(source, dest):
    """The files a clone has: git's tracked and untracked-but-not-ignored files, or (no git) the
    tree without build folders."""
    files = None
    if (source / ".git").exists() and shutil.which("git"):
        out = subprocess.run(["git", "-C", str(source), "ls-files", "-z", "--cached", "--others",
                              "--exclude-standard"], check=True, capture_output=True).stdout
        files = [f for f in out.decode().split("\0") if f]
    if files is None:
        shutil.copytree(source, dest, ignore=shutil.ignore_patterns(
            "build*", ".git", "results", "out", "__pycache__"))
        return
    for f in files:
        src = source / f
        if src.is_file():
            (dest / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / f)


def pip_test(source, work, version):
    python = sys.executable
    probe = subprocess.run([python, "-c", "import ensurepip, wheel"], capture_output=True)
    if probe.returncode != 0:
        skip(f"{python} lacks ensurepip or wheel (Debian: python3-venv, python3-wheel): "
             + probe.stderr.decode().strip().splitlines()[-1])
    if not shutil.which("cmake"):
        skip("no cmake")
    shutil.rmtree(work, ignore_errors=True)
    (work / "src").mkdir(parents=True)
    copy_source(source, work / "src")
    env = clean_env()
    # <copy>/build as <source>/build: the compilations' relative paths equal the test build's.
    env["RKHS_CMAKE_BUILD_DIR"] = "build"
    venv = work / "venv"
    run([python, "-m", "venv", "--system-site-packages", venv], env=env)
    vpython = venv / "bin" / "python"
    before = ccache_stats(env)
    run([vpython, "-m", "pip", "install", "-v", "--no-build-isolation", work / "src"], env=env,
        cwd=work)   # -v: CMake's output, in the test's log
    after = ccache_stats(env)
    if before is not None and after is not None:
        # How many of the compilations were the test build's (informational: a cold cache, or a
        # test build made without ccache, compiles everything and is as correct).
        hits = sum(after.get(k, 0) - before.get(k, 0)
                   for k in ("direct_cache_hit", "preprocessed_cache_hit"))
        misses = after.get("cache_miss", 0) - before.get("cache_miss", 0)
        print(f"ccache: {hits} of the pip build's {hits + misses} compilations were cache hits")
    site = subprocess.run([vpython, "-c", "import sysconfig; print(sysconfig.get_path('platlib'))"],
                          check=True, capture_output=True, text=True, env=env).stdout.strip()
    run([vpython, "-c", CHECK, version, site, "1"], env=env, cwd=work)


def install_test(build, work, version, python_dir):
    if not shutil.which("cmake"):
        skip("no cmake")
    shutil.rmtree(work, ignore_errors=True)
    prefix = work / "prefix"
    env = clean_env()
    run(["cmake", "--install", build, "--prefix", prefix], env=env)
    run([prefix / "bin" / "rkhs", "--help"], env=env, stdout=subprocess.DEVNULL)
    site = prefix / python_dir
    env["PYTHONPATH"] = str(site)
    run([sys.executable, "-c", CHECK, version, site, "0"], env=env, cwd=work)
    if sys.prefix == "/usr" and sys.executable.startswith("/usr/bin/"):
        local = os.path.join("/usr/local", python_dir)
        assert local in sys.path, f"{local} (prefix /usr/local) is not on Debian python3's {sys.path}"
        print(f"with --prefix /usr/local: {local}, on {sys.executable}'s sys.path: ok")


def main(argv):
    mode = argv[1] if len(argv) > 1 else ""
    if mode == "pip" and len(argv) == 5:
        pip_test(Path(argv[2]), Path(argv[3]), argv[4])
    elif mode == "install" and len(argv) == 6:
        install_test(Path(argv[2]), Path(argv[3]), argv[4], argv[5])
    else:
        sys.exit(__doc__)


if __name__ == "__main__":
    main(sys.argv)

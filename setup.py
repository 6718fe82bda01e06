"""Builds the Python module rkhs with CMake: `pip install --no-build-isolation .`.

build_ext configures the project (Release; Ninja when it is on PATH and CMAKE_GENERATOR is not
set; the interpreter running this file as the target Python; no tests, benchmarks), builds only
the extension target rkhs_python and what it links, and copies the package CMake lays out in
<build>/python/rkhs (the extension, the pure-Python files, the type stubs and py.typed) into the
wheel. The version is the one of project() in CMakeLists.txt.

Environment: RKHS_CMAKE_ARGS adds configure arguments (e.g. "-DRKHS_NATIVE=OFF" for a module
that runs on other x86-64 machines); RKHS_CMAKE_BUILD_DIR is the CMake build folder (relative to
this file's folder, or absolute; default setuptools' build_temp/cmake), which a later install
reuses incrementally; CMAKE_BUILD_PARALLEL_LEVEL sets the build jobs; CMAKE_GENERATOR and
CMAKE_CXX_COMPILER_LAUNCHER (e.g. ccache) are read by CMake itself.
"""
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

SOURCE_DIR = Path(__file__).resolve().parent


def project_version():
    text = (SOURCE_DIR / "CMakeLists.txt").read_text(encoding="utf-8")
    m = re.search(r"project\(\s*rkhs_rl\s+VERSION\s+([0-9][0-9.]*)", text)
    if not m:
        sys.exit("setup.py: no `project(rkhs_rl VERSION x.y.z` in CMakeLists.txt")
    return m.group(1)


class CMakeBuild(build_ext):
    def build_extension(self, ext):
        build_dir = Path(self.build_temp).resolve() / "cmake"
        if os.environ.get("RKHS_CMAKE_BUILD_DIR"):
            build_dir = SOURCE_DIR / os.environ["RKHS_CMAKE_BUILD_DIR"]  # absolute stays absolute
        configure = ["cmake", "-S", str(SOURCE_DIR), "-B", str(build_dir),
                     "-DCMAKE_BUILD_TYPE=Release", f"-DPython_EXECUTABLE={sys.executable}",
                     "-DRKHS_BUILD_PYTHON=ON", "-DRKHS_BUILD_TESTS=OFF",
                     "-DRKHS_BUILD_BENCH=OFF"]
        if not os.environ.get("CMAKE_GENERATOR") and shutil.which("ninja"):
            configure += ["-G", "Ninja"]
        configure += shlex.split(os.environ.get("RKHS_CMAKE_ARGS", ""))
        jobs = os.environ.get("CMAKE_BUILD_PARALLEL_LEVEL") or str(os.cpu_count() or 1)
        subprocess.run(configure, check=True)
        subprocess.run(["cmake", "--build", str(build_dir), "--target", "rkhs_python",
                        "--parallel", jobs], check=True)
        package = build_dir / "python" / "rkhs"
        target = Path(self.get_ext_fullpath(ext.name)).parent
        target.mkdir(parents=True, exist_ok=True)
        for f in package.iterdir():
            if f.is_file():
                shutil.copy2(f, target / f.name)


# The egg-info of the metadata goes next to the build, not into python/.
EGG_BASE = Path("build") / "egg-info"
EGG_BASE.mkdir(parents=True, exist_ok=True)
setup(version=project_version(),
      ext_modules=[Extension("rkhs._rkhs", sources=[])],
      cmdclass={"build_ext": CMakeBuild},
      options={"egg_info": {"egg_base": str(EGG_BASE)}})

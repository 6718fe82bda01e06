#!/usr/bin/env python3
"""A build with -DRKHS_WITH_MPI=OFF, checked from a build with MPI without building it twice.

Usage: configure_without_mpi_test.py SOURCE_DIR FOLDER [CMAKE_ARGUMENT...]

Configures SOURCE_DIR into FOLDER (emptied first) with RKHS_WITH_MPI=OFF and the CMake arguments
given (the parent build's generator, compiler, build type, RKHS_BUILD_PYTHON), then checks that
  - the configure succeeds and the cache says RKHS_WITH_MPI=OFF;
  - the build files compile src/base/comm_serial.cpp, not comm_mpi.cpp, and link no libmpi;
  - no mpirun test (mpi_*) is registered, the other script tests are (layering, slurm_sweep),
    and the configure says why the mpirun tests are missing;
  - comm_serial.cpp, the one source only that build compiles, compiles with that build's
    flags and warnings as errors (-fsyntax-only: a couple of seconds; the rest of the sources
    are the ones the MPI build compiles too).
7-40 s, most of it CMake's configure. The full build without MPI and its test run are
described in docs/developer_guide.md ("A build without MPI").
"""
import json
import os
import re
import shlex
import shutil
import subprocess
import sys


def fail(message):
    sys.exit(f"FAIL: {message}")


def build_files(folder):
    """The text of the files that say what is compiled and linked (Ninja's or Makefiles')."""
    texts = []
    for root, _, names in os.walk(folder):
        for name in names:
            if name in ("build.ninja", "link.txt", "build.make") or (
                    name.endswith(".cpp") and os.sep + "unity" + os.sep in root + os.sep):
                with open(os.path.join(root, name), errors="replace") as f:
                    texts.append(f.read())
    return "\n".join(texts)


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    source, folder = os.path.abspath(sys.argv[1]), os.path.abspath(sys.argv[2])
    shutil.rmtree(folder, ignore_errors=True)
    cmd = ["cmake", "-S", source, "-B", folder] + sys.argv[3:] + [
        "-DRKHS_WITH_MPI=OFF", "-DRKHS_BUILD_BENCH=OFF"]
    # Not CMAKE_CXX_COMPILER_LAUNCHER: nothing is compiled through the build files here.
    env = {k: v for k, v in os.environ.items() if k != "CMAKE_CXX_COMPILER_LAUNCHER"}
    p = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if p.returncode != 0:
        fail(f"configure without MPI: exit {p.returncode}\n{p.stdout}\n{p.stderr}")
    with open(os.path.join(folder, "CMakeCache.txt")) as f:
        if "RKHS_WITH_MPI:BOOL=OFF" not in f.read().splitlines():
            fail("the cache does not say RKHS_WITH_MPI:BOOL=OFF")
    if "RKHS_WITH_MPI is OFF: the mpirun tests" not in p.stdout:
        fail(f"the configure does not say why the mpirun tests are missing:\n{p.stdout}")

    text = build_files(folder)
    if "comm_serial.cpp" not in text:
        fail("the build files do not compile src/base/comm_serial.cpp")
    for absent in ("comm_mpi.cpp", "libmpi"):
        if absent in text:
            fail(f"the build files without MPI name {absent}")

    p = subprocess.run(["ctest", "--test-dir", folder, "-N"], capture_output=True, text=True)
    if p.returncode != 0:
        fail(f"ctest -N: exit {p.returncode}\n{p.stderr}")
    names = re.findall(r"Test\s+#\d+: (\S+)", p.stdout)
    mpi = [n for n in names if n.startswith("mpi_")]
    if mpi:
        fail(f"mpirun tests registered without MPI: {mpi}")
    for want in ("layering", "slurm_sweep"):
        if want not in names:
            fail(f"{want} is not registered in the build without MPI (tests: {names})")

    # comm_serial.cpp with the flags of its module's compilations (the first unity batch of
    # rkhs_base, or its own entry), without the precompiled header (not built here).
    with open(os.path.join(folder, "compile_commands.json")) as f:
        entries = json.load(f)
    base = [e for e in entries if "rkhs_base.dir" in e.get("output", e["command"])]
    if not base:
        fail("compile_commands.json has no compilation of rkhs_base")
    args = shlex.split(base[0]["command"])
    flags, skip = [], False
    for a in args[1:]:
        if skip:
            skip = False
        elif a in ("-o", "-c", "-include", "-MF", "-MT", "-MQ"):
            skip = True
        elif a not in ("-Winvalid-pch", "-MD", "-MMD"):
            flags.append(a)
    compile_cmd = [args[0]] + flags + ["-Werror", "-fsyntax-only",
                                       os.path.join(source, "src", "base", "comm_serial.cpp")]
    p = subprocess.run(compile_cmd, capture_output=True, text=True, cwd=base[0]["directory"])
    if p.returncode != 0:
        fail(f"comm_serial.cpp does not compile without MPI:\n{' '.join(compile_cmd)}\n{p.stderr}")
    print(f"without MPI: configured, comm_serial.cpp compiles, {len(names)} tests registered "
          "(no mpirun test)")


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Where a test file's compile time goes: compiles the file's preamble (everything before its
first TEST) alone, then the preamble plus one TEST at a time, with the flags CMake records in
BUILD/compile_commands.json and -ftime-report, and prints GCC's user seconds of each TEST beyond
the preamble (docs/developer_guide.md, "Build time").

  scripts/compile_profile.py [--build build] tests/envs/pendulum_test.cpp [more files ...]

Each compilation takes as long as the preamble plus its test; run it on a quiet machine.
"""
import argparse
import json
import os
import re
import subprocess
import sys
import tempfile

TEST_START = r'(?:TEST|TEST_F|TEST_P|TYPED_TEST|INSTANTIATE_TEST_SUITE_P)\('


def gcc_seconds(command, directory, source, text):
    with tempfile.TemporaryDirectory(prefix="rkhs_compile_profile_") as tmp:
        cpp, obj = os.path.join(tmp, "one.cpp"), os.path.join(tmp, "one.o")
        with open(cpp, "w") as f:
            f.write(text)
        cmd = re.sub(r" -o \S+", " -o " + obj, command)
        cmd = re.sub(r" -MD -MT \S+ -MF \S+", "", cmd)
        # The test's own folder stays on the include path (its "..." includes).
        cmd = cmd.replace("-c " + source, f"-I{os.path.dirname(source)} -c {cpp}")
        out = subprocess.run(cmd + " -ftime-report", shell=True, cwd=directory,
                             capture_output=True, text=True).stderr
    total = [line for line in out.splitlines() if line.strip().startswith("TOTAL")]
    if not total:
        sys.exit(f"compile failed:\n{out[-2000:]}")
    return float(total[0].split(":")[1].split()[0])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build", default="build")
    ap.add_argument("files", nargs="+")
    args = ap.parse_args()
    with open(os.path.join(args.build, "compile_commands.json")) as f:
        commands = {e["file"]: e for e in json.load(f)}
    for name in args.files:
        path = os.path.abspath(name)
        if path not in commands:
            sys.exit(f"{name}: not in {args.build}/compile_commands.json")
        entry = commands[path]
        src = open(path).read()
        first = re.search(r"\n" + TEST_START, src)
        if not first:
            sys.exit(f"{name}: no TEST")
        head, rest = src[: first.start() + 1], src[first.start() + 1:]
        tests = re.split(r"\n(?=" + TEST_START + ")", rest)
        closing = re.search(r"\n((?:}  // namespace[^\n]*\n?)+)\s*$", tests[-1])
        tail = closing.group(1) if closing else ""
        if closing:
            tests[-1] = tests[-1][: closing.start()]
        base = gcc_seconds(entry["command"], entry["directory"], path, head + "\n" + tail)
        print(f"== {name}: preamble alone {base:.1f} s", flush=True)
        for t in tests:
            s = gcc_seconds(entry["command"], entry["directory"], path, head + t + "\n" + tail)
            print(f"{s - base:7.1f} s  {t.splitlines()[0][:100]}", flush=True)


if __name__ == "__main__":
    main()

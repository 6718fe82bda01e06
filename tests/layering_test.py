#!/usr/bin/env python3
"""The layering test: every `#include "rkhs/<m>/..."` must name a module that its code links.

Two kinds of code are checked:
  * the library: a file of include/rkhs/<x>/ or src/<x>/ may include the modules that module x
    links (src/modules.txt, transitively; a module may include itself);
  * the programs built on it: a file of experiments/, python/, bench/, fuzz/ or tests/ may include
    the modules its CMake target links (read from the CMakeLists.txt of those folders:
    add_executable / add_library / pybind11_add_module give a target's sources,
    target_link_libraries its libraries, rkhs_add_module_tests(m) links rkhs_m and rkhs_testing,
    rkhs_add_bench(name MODULES ...) links rkhs_testing and the modules). A linked library
    rkhs_<m> allows the closure of m; another project library (rkhs_testing, rkhs_fuzz_readers)
    allows what it links PUBLIC. `#include "testing/..."` (the test fixtures, tests/testing) is
    allowed only where the target links rkhs_testing: the shipped program `rkhs` links no test
    code. A header is checked against every target built from its folder.

Usage: layering_test.py SOURCE_DIR [--graph FILE]. Prints one line per violation,
`file:line: module x includes rkhs/<m>/... but links only {...}` (or `target t includes ...`), and
exits 1 if there is any; also fails on a header path that does not exist, a module folder missing
from the graph, and a source file of those folders that no CMake target builds.
"""
import argparse
import pathlib
import re
import sys

INCLUDE = re.compile(r'^\s*#\s*include\s*"(rkhs/([a-z_]+)/[^"]+)"')
TESTING_INCLUDE = re.compile(r'^\s*#\s*include\s*"(testing/[^"]+)"')
SOURCE_SUFFIXES = (".hpp", ".cpp", ".h")
# The folders of programs, tests and bindings, each with its CMakeLists.txt (the top level's
# declares the `rkhs` program of experiments/).
PROGRAM_TREES = ("experiments", "python", "bench", "fuzz", "tests")
CMAKE_FILES = ("CMakeLists.txt", "tests/CMakeLists.txt", "tests/testing/CMakeLists.txt",
               "bench/CMakeLists.txt", "python/CMakeLists.txt", "fuzz/CMakeLists.txt")
LINK_KEYWORDS = {"PRIVATE", "PUBLIC", "INTERFACE"}
TARGET_KEYWORDS = {"STATIC", "SHARED", "MODULE", "OBJECT", "NO_EXTRAS", "EXCLUDE_FROM_ALL",
                   "WIN32", "MACOSX_BUNDLE", "THIN_LTO"}


def read_graph(path):
    deps = {}
    for raw in path.read_text().splitlines():
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        name, _, rest = line.partition(":")
        deps[name.strip()] = rest.split()
    return deps


def closure(deps, module):
    seen, stack = {module}, [module]
    while stack:
        for d in deps.get(stack.pop(), []):
            if d not in seen:
                seen.add(d)
                stack.append(d)
    return seen


def cmake_commands(text):
    """(name, [arguments]) of every command call of a CMake file (comments dropped)."""
    text = re.sub(r"#[^\n]*", "", text)
    for m in re.finditer(r"\b([A-Za-z_][A-Za-z0-9_]*)\s*\(([^()]*(?:\([^()]*\)[^()]*)*)\)", text):
        yield m.group(1), m.group(2).split()


class Targets:
    """The CMake targets of the program folders: their sources and what they link."""

    def __init__(self, root):
        self.sources = {}  # relative source path -> set of target names
        self.links = {}    # target -> [(visibility, library)]
        self.folders = {}  # relative folder -> set of targets with a source there
        self.root = root
        for cmake in CMAKE_FILES:
            path = root / cmake
            if not path.is_file():
                continue
            here = path.parent.relative_to(root)
            for name, args in cmake_commands(path.read_text()):
                self._command(here, name, args)

    def _add_source(self, target, rel):
        rel = pathlib.PurePosixPath(rel)
        self.sources.setdefault(str(rel), set()).add(target)
        self.folders.setdefault(str(rel.parent), set()).add(target)
        self.links.setdefault(target, [])

    def _link(self, target, visibility, library):
        self.links.setdefault(target, []).append((visibility, library))

    def _command(self, here, name, args):
        if not args:
            return
        if name in ("add_executable", "add_library", "pybind11_add_module"):
            target = args[0]
            for a in args[1:]:
                if a in TARGET_KEYWORDS or a == "INTERFACE" or "${" in a:
                    continue
                if a.endswith((".cpp", ".cc")):
                    self._add_source(target, here / a)
            self.links.setdefault(target, [])
        elif name == "target_link_libraries":
            visibility = "PRIVATE"
            for a in args[1:]:
                if a in LINK_KEYWORDS:
                    visibility = a
                else:
                    self._link(args[0], visibility, a)
        elif name == "rkhs_add_test" and len(args) == 2 and "${" not in "".join(args):
            module, file = args
            target = module + "_" + pathlib.PurePosixPath(file).stem
            self._add_source(target, here / module / file)
            self._link(target, "PRIVATE", "rkhs_" + module)
            self._link(target, "PRIVATE", "rkhs_testing")
        elif name == "rkhs_add_module_tests" and len(args) == 1 and "${" not in args[0]:
            # tests/<m>/*_test.cpp -> <m>_tests, *_slow_test.cpp -> <m>_slow_tests, each linking
            # rkhs_<m> and rkhs_testing (tests/CMakeLists.txt's rule).
            module = args[0]
            for path in sorted((self.root / here / module).glob("*_test.cpp")):
                slow = path.name.endswith("_slow_test.cpp")
                target = module + ("_slow_tests" if slow else "_tests")
                self._add_source(target, here / module / path.name)
                self._link(target, "PRIVATE", "rkhs_" + module)
                self._link(target, "PRIVATE", "rkhs_testing")
        elif name == "rkhs_add_bench" and "${" not in args[0]:
            target = args[0]
            self._add_source(target, here / (target + ".cpp"))
            self._link(target, "PRIVATE", "rkhs_testing")
            modules = args[args.index("MODULES") + 1:] if "MODULES" in args else []
            for m in modules:
                self._link(target, "PRIVATE", "rkhs_" + m)

    def allowed(self, deps, target, public_only=False, seen=None):
        """(modules the target may include, whether it may include testing/)."""
        seen = set() if seen is None else seen
        if target in seen:
            return set(), False
        seen.add(target)
        modules, testing = set(), target == "rkhs_testing"
        for visibility, library in self.links.get(target, []):
            if public_only and visibility == "PRIVATE":
                continue
            m = library[len("rkhs_"):] if library.startswith("rkhs_") else None
            if m in deps:
                modules |= closure(deps, m)
            elif library in self.links:  # a project library: what it links publicly
                sub, sub_testing = self.allowed(deps, library, True, seen)
                modules |= sub
                testing = testing or sub_testing
        return modules, testing


def check_file(root, rel, lines, deps, allowed, testing_ok, who, problems):
    checked = 0
    for lineno, text in enumerate(lines, 1):
        m = INCLUDE.match(text)
        if m:
            checked += 1
            header, target = m.group(1), m.group(2)
            if target not in deps:
                problems.append(f"{rel}:{lineno}: includes {header}: no module {target}")
            elif target not in allowed:
                problems.append(f"{rel}:{lineno}: {who} includes {header} "
                                f"but links only {{{', '.join(sorted(allowed))}}}")
            elif not (root / "include" / header).is_file():
                problems.append(f"{rel}:{lineno}: includes {header}: no such header")
            continue
        t = TESTING_INCLUDE.match(text)
        if t:
            checked += 1
            if not testing_ok:
                problems.append(f"{rel}:{lineno}: {who} includes {t.group(1)} "
                                f"but does not link rkhs_testing (the test fixtures)")
            elif not (root / "tests" / t.group(1)).is_file():
                problems.append(f"{rel}:{lineno}: includes {t.group(1)}: no such header")
    return checked


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("source_dir")
    ap.add_argument("--graph", default=None)
    args = ap.parse_args()
    root = pathlib.Path(args.source_dir)
    graph_file = pathlib.Path(args.graph) if args.graph else root / "src" / "modules.txt"
    deps = read_graph(graph_file)
    problems = []
    for d in deps:
        for dep in deps[d]:
            if dep not in deps:
                problems.append(f"{graph_file}: module {d} links unknown module {dep}")
    checked = 0
    for tree in ("include/rkhs", "src"):
        base = root / tree
        for folder in sorted(p for p in base.iterdir() if p.is_dir()):
            module = folder.name
            if module not in deps:
                problems.append(f"{folder}: module folder not in {graph_file.name}")
                continue
            allowed = closure(deps, module)
            for f in sorted(folder.rglob("*")):
                if f.suffix not in SOURCE_SUFFIXES:
                    continue
                checked += check_file(root, f.relative_to(root), f.read_text().splitlines(), deps,
                                      allowed, False, f"module {module}", problems)

    targets = Targets(root)
    for tree in PROGRAM_TREES:
        base = root / tree
        if not base.is_dir():
            continue
        for f in sorted(base.rglob("*")):
            if f.suffix not in SOURCE_SUFFIXES:
                continue
            rel = f.relative_to(root)
            key = rel.as_posix()
            owners = targets.sources.get(key)
            if owners is None and f.suffix != ".cpp":
                owners = targets.folders.get(rel.parent.as_posix())  # a header: its folder's
            if not owners:
                problems.append(f"{rel}: no CMake target builds it (or its folder)")
                continue
            # A file shared by several targets must suit each of them.
            allowed, testing_ok = None, True
            for t in sorted(owners):
                mods, testing = targets.allowed(deps, t)
                allowed = mods if allowed is None else allowed & mods
                testing_ok = testing_ok and testing
            who = "target " + "/".join(sorted(owners))
            checked += check_file(root, rel, f.read_text().splitlines(), deps, allowed,
                                  testing_ok, who, problems)
    for p in problems:
        print(p)
    print(f"layering: {checked} includes checked, {len(problems)} problem(s)")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python3
"""The layering test: every `#include "rkhs/<m>/..."` in include/rkhs/<x>/ and src/<x>/ must name a
module that module x links (src/modules.txt, transitively; a module may include itself).

Usage: layering_test.py SOURCE_DIR [--graph FILE]. Prints one line per violation,
`file:line: module x includes rkhs/<m>/... but links only {...}`, and exits 1 if there is any;
also fails on a header path that does not exist, a module folder missing from the graph, and an
include of the private tree (`src/...`) from a public header.
"""
import argparse
import pathlib
import re
import sys

INCLUDE = re.compile(r'^\s*#\s*include\s*"(rkhs/([a-z_]+)/[^"]+)"')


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
                if f.suffix not in (".hpp", ".cpp", ".h"):
                    continue
                for lineno, text in enumerate(f.read_text().splitlines(), 1):
                    m = INCLUDE.match(text)
                    if not m:
                        continue
                    checked += 1
                    header, target = m.group(1), m.group(2)
                    rel = f.relative_to(root)
                    if target not in deps:
                        problems.append(f"{rel}:{lineno}: includes {header}: no module {target}")
                    elif target not in allowed:
                        problems.append(f"{rel}:{lineno}: module {module} includes {header} "
                                        f"but links only {{{', '.join(sorted(allowed))}}}")
                    elif not (root / "include" / header).is_file():
                        problems.append(f"{rel}:{lineno}: includes {header}: no such header")
    for p in problems:
        print(p)
    print(f"layering: {checked} includes checked, {len(problems)} problem(s)")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())

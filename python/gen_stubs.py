#!/usr/bin/env python3
"""Writes the type stub _rkhs.pyi of the built extension rkhs._rkhs (PEP 561; pybind11-stubgen is
not a Debian package). It loads the extension file alone (not the package, so NumPy is not needed)
and writes one declaration per public name, from what pybind11 puts in the docstrings: their first
line(s) are the signatures, `name(arg: type = default, ...) -> type` (one per overload after
"Overloaded function."). A type that is not a Python expression over known names (a C++ type
pybind11 could not name) becomes Any; defaults become `...`, as in every stub. The result is
checked with ast.parse before it is written.

  gen_stubs.py EXTENSION_FILE OUTPUT_PYI
"""
import ast
import builtins
import importlib.machinery
import importlib.util
import inspect
import keyword
import re
import sys

MODULE = "rkhs._rkhs"
TYPING = {"Any", "Callable", "Dict", "Iterable", "Iterator", "List", "Optional", "Sequence",
          "Set", "Tuple", "Union"}
# Names pybind11 writes that are not Python types.
RENAMES = {"buffer": "Any", "capsule": "Any", "function": "Callable", "iterable": "Iterable",
           "iterator": "Iterator", "handle": "Any", "args": "Any", "kwargs": "Any"}
KNOWN_ROOTS = TYPING | {"numpy", "os", "None"} | {n for n in dir(builtins) if n[0].islower()}


def load_extension(path):
    loader = importlib.machinery.ExtensionFileLoader(MODULE, path)
    spec = importlib.util.spec_from_file_location(MODULE, path, loader=loader)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def outside_quotes(text):
    """(index, character, bracket depth before it) for each character outside quotes; `->` is
    not a bracket."""
    depth, quote, i = 0, None, 0
    while i < len(text):
        c = text[i]
        if quote:
            if c == "\\":
                i += 1
            elif c == quote:
                quote = None
        elif c in "'\"":
            quote = c
        else:
            yield i, c, depth
            if c in "([{<":
                depth += 1
            elif c in ")]}>" and not (c == ">" and text[i - 1:i] == "-"):
                depth -= 1
        i += 1


def split_top(text, sep=","):
    """Splits at `sep` (one character) outside brackets and quotes."""
    parts, start = [], 0
    for i, c, depth in outside_quotes(text):
        if c == sep and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    return parts


def strip_subscript(text, prefix):
    """`numpy.ndarray[numpy.float64[m, n], flags.f_contiguous]` -> `numpy.ndarray`."""
    out, i = [], 0
    while True:
        j = text.find(prefix + "[", i)
        if j < 0:
            return "".join(out) + text[i:]
        k = j + len(prefix)
        out.append(text[i:k])
        depth = 0
        while k < len(text):
            depth += {"[": 1, "]": -1}.get(text[k], 0)
            k += 1
            if depth == 0:
                break
        i = k


class Types:
    def __init__(self, local_names):
        self.local = set(local_names)

    def annotation(self, text):
        """A valid annotation for a pybind11 type name, or Any."""
        text = text.strip().replace(MODULE + ".", "")
        text = strip_subscript(text, "numpy.ndarray")
        for old, new in RENAMES.items():
            text = re.sub(r"(?<![\w.])%s(?![\w.])" % old, new, text)
        try:
            tree = ast.parse(text, mode="eval")
        except SyntaxError:
            return "Any"
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and node.value is not None:
                return "Any"
            if isinstance(node, ast.Name) and node.id not in KNOWN_ROOTS | self.local:
                return "Any"
            if not isinstance(node, (ast.Expression, ast.Name, ast.Attribute, ast.Subscript,
                                     ast.Tuple, ast.List, ast.Load, ast.Constant)):
                return "Any"
        return text


def parse_signature(line):
    """`name(params) -> ret` -> (name, [param texts], ret) or None."""
    m = re.match(r"\s*(\w*)\(", line)
    if not m:
        return None
    start = m.end() - 1
    end = next((i for i, c, depth in outside_quotes(line[start:]) if c == ")" and depth == 1),
               None)
    if end is None:
        return None
    params, rest = line[start + 1:start + end], line[start + end + 1:].strip()
    ret = rest[2:].strip() if rest.startswith("->") else None
    if rest and ret is None:
        return None
    return m.group(1), [p.strip() for p in split_top(params) if p.strip()], ret


def signatures(doc, name):
    """The signatures at the head of a pybind11 docstring (several for an overload set) and the
    rest of the text."""
    lines = (doc or "").splitlines()
    if not lines:
        return [], ""
    first = parse_signature(lines[0])
    if first is None or (first[0] and first[0] != name):
        return [], doc or ""
    if len(lines) > 1 and lines[1].strip() == "Overloaded function.":
        sigs, text = [], []
        for line in lines[2:]:
            m = re.match(r"(\d+)\. (.*)$", line)
            sig = parse_signature(m.group(2)) if m else None
            if sig and sig[0] == first[0]:
                sigs.append(sig)
            elif line.strip():
                text.append(line)
        return sigs, "\n".join(text)
    return [first], "\n".join(lines[1:]).strip()


def docstring(text, indent):
    text = text.strip()
    if not text:
        return ""
    body = text.replace("\\", "\\\\").replace('"""', '\\"\\"\\"')
    lines = body.split("\n")
    body = "\n".join(lines[:1] + [indent + line if line.strip() else "" for line in lines[1:]])
    if body.endswith('"'):
        body = body[:-1] + '\\"'
    return f'{indent}"""{body}"""\n'


class Writer:
    def __init__(self, module):
        self.module = module
        self.types = Types(n for n in dir(module) if inspect.isclass(getattr(module, n)))
        self.out = []

    def emit(self, text):
        self.out.append(text)

    def params(self, params, method):
        out = []
        for i, p in enumerate(params):
            if p in ("*", "/"):
                out.append(p)
                continue
            head, _, default = p.partition("=")
            name, _, ann = head.partition(":")
            name = name.strip()
            bare = name.lstrip("*")
            if not bare.isidentifier() or keyword.iskeyword(bare):
                return None
            if method and i == 0 and name == "self":
                out.append("self")
                continue
            text = name
            if ann.strip():
                text += ": " + self.types.annotation(ann)
            if default.strip():
                text += " = ..."
            out.append(text)
        return out

    def function(self, name, obj, indent, method=False, static=False):
        sigs, text = signatures(getattr(obj, "__doc__", None), name)
        defs = []
        for _, params, ret in sigs:
            ps = self.params(params, method and not static)
            if ps is None:
                continue
            r = self.types.annotation(ret) if ret else "Any"
            defs.append(f"def {name}({', '.join(ps)}) -> {r}:")
        if not defs:
            defs = [f"def {name}(self, *args: Any, **kwargs: Any) -> Any:" if method and not static
                    else f"def {name}(*args: Any, **kwargs: Any) -> Any:"]
        for d in defs:
            if len(defs) > 1:
                self.emit(f"{indent}@overload\n")
            if static:
                self.emit(f"{indent}@staticmethod\n")
            doc = docstring(text, indent + "    ")
            self.emit(f"{indent}{d}\n{doc}" if doc else f"{indent}{d} ...\n")
            if doc:
                self.emit(f"{indent}    ...\n")

    def prop(self, name, prop, indent):
        ret = "Any"
        sigs, _ = signatures(getattr(prop.fget, "__doc__", None), "")
        if sigs and sigs[0][2]:
            ret = self.types.annotation(sigs[0][2])
        self.emit(f"{indent}@property\n{indent}def {name}(self) -> {ret}:\n")
        self.emit(docstring(prop.__doc__ or "", indent + "    ") + f"{indent}    ...\n")
        if prop.fset is not None:
            self.emit(f"{indent}@{name}.setter\n{indent}def {name}(self, value: {ret}) -> None: ...\n")

    def klass(self, name, cls, indent):
        bases = [b for b in cls.__bases__ if b.__name__ != "pybind11_object"]
        names = [(b.__name__ if b.__module__ in (MODULE, "builtins") else "Any") for b in bases]
        self.emit(f"{indent}class {name}({', '.join(names)}):\n" if names
                  else f"{indent}class {name}:\n")
        inner = indent + "    "
        self.emit(docstring(cls.__doc__ or "", inner))
        body = len(self.out)
        for member, value in cls.__dict__.items():
            if member in ("__doc__", "__module__", "__dict__", "__weakref__", "__new__",
                          "__qualname__", "__members__", "__entries"):
                continue
            if isinstance(value, property):
                if not member.startswith("__"):
                    self.prop(member, value, inner)
            elif isinstance(value, staticmethod):
                self.function(member, value.__func__, inner, method=True, static=True)
            elif inspect.isclass(value):
                self.klass(member, value, inner)
            elif callable(value) and "(" in (getattr(value, "__doc__", None) or ""):
                if member.startswith("_") and not member.startswith("__"):
                    continue
                if not signatures(value.__doc__, member)[0] and member.startswith("__"):
                    continue   # a slot wrapper of the base class, not a binding
                self.function(member, value, inner, method=True)
            elif isinstance(value, cls):   # enum values
                self.emit(f"{inner}{member}: ClassVar[{name}]\n")
            elif not member.startswith("_") and not callable(value):
                self.emit(f"{inner}{member}: ClassVar[{type(value).__name__}]\n")
        if len(self.out) == body:
            self.emit(f"{inner}...\n")

    def write(self):
        m = self.module
        self.emit(f"# Generated by python/gen_stubs.py from the built {MODULE}: do not edit.\n")
        self.emit(docstring(m.__doc__ or "", ""))
        self.emit("import os\nfrom typing import " + ", ".join(sorted(TYPING | {"ClassVar", "overload"}))
                  + "\n\nimport numpy\n\n")
        public = sorted(n for n in dir(m) if not n.startswith("_"))
        # Classes first (in dependency order of their bases), then functions and constants.
        classes = [n for n in public if inspect.isclass(getattr(m, n))]
        done = set()

        def emit_class(n):
            if n in done:
                return
            done.add(n)
            for b in getattr(m, n).__bases__:
                if b.__name__ in classes:
                    emit_class(b.__name__)
            self.klass(n, getattr(m, n), "")
            self.emit("\n")

        for n in classes:
            emit_class(n)
        for n in public:
            v = getattr(m, n)
            if inspect.isclass(v):
                continue
            if callable(v):
                self.function(n, v, "")
            elif isinstance(v, (bool, int, float, str)):
                self.emit(f"{n}: {type(v).__name__}\n")
            else:
                self.emit(f"{n}: Any\n")
        if isinstance(getattr(m, "__version__", None), str):
            self.emit("__version__: str\n")
        return "".join(self.out)


def main(argv):
    if len(argv) != 3:
        sys.exit(__doc__)
    text = Writer(load_extension(argv[1])).write()
    ast.parse(text, filename=argv[2])
    with open(argv[2], "w", encoding="utf-8") as f:
        f.write(text)


if __name__ == "__main__":
    main(sys.argv)

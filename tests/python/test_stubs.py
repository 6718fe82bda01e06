"""The type stub rkhs/_rkhs.pyi that the build writes (python/gen_stubs.py) and py.typed: the stub
parses, declares every public name of the extension and every public member of its classes, and
the signatures it could read are there (not the catch-all fallback)."""
import ast
import inspect
import pathlib

import rkhs
from rkhs import _rkhs

PACKAGE = pathlib.Path(rkhs.__file__).parent
STUB = ast.parse((PACKAGE / "_rkhs.pyi").read_text(encoding="utf-8"))


def declared(body):
    names = set()
    for node in body:
        if isinstance(node, (ast.ClassDef, ast.FunctionDef)):
            names.add(node.name)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
    return names


def public(obj):
    return {n for n in dir(obj) if not n.startswith("_")}


def test_py_typed():
    assert (PACKAGE / "py.typed").is_file()


def test_every_public_name_is_declared():
    assert public(_rkhs) - declared(STUB.body) == set()
    assert "__version__" in declared(STUB.body)


def test_every_public_class_member_is_declared():
    classes = {n.name: n for n in STUB.body if isinstance(n, ast.ClassDef)}
    for name in public(_rkhs):
        cls = getattr(_rkhs, name)
        if not inspect.isclass(cls) or issubclass(cls, BaseException):
            continue
        own = {m for m in vars(cls) if not m.startswith("_")}
        assert own - declared(classes[name].body) == set(), name


def test_signatures_are_read():
    functions = {n.name: n for n in STUB.body if isinstance(n, ast.FunctionDef)}
    make = functions["make"]
    assert [a.arg for a in make.args.args][:1] == ["name"]
    assert ast.unparse(make.returns) == "Env"
    kernel = next(n for n in STUB.body if isinstance(n, ast.ClassDef) and n.name == "Kernel")
    gram = next(n for n in kernel.body if isinstance(n, ast.FunctionDef) and n.name == "gram")
    assert [a.arg for a in gram.args.args][:2] == ["self", "X"]
    assert ast.unparse(gram.returns) == "numpy.ndarray"

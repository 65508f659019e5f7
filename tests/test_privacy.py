"""No module reads another module's underscored names: an attribute ``_x`` (one leading
underscore, not a dunder) is read only through ``self`` or ``cls``, or inside the class that
defines it (another instance of the same class), and no module imports a name ``_x`` from
another (``from m import _x``); an AST walk over every flexlink module."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "flexlink"


def private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def own(cls: ast.ClassDef) -> set[str]:
    """The underscored names a class defines: in its body, and as ``self._x = ...``."""
    names = {n.name for n in cls.body if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))}
    names |= {t.id for n in cls.body if isinstance(n, (ast.Assign, ast.AnnAssign))
              for t in (n.targets if isinstance(n, ast.Assign) else [n.target]) if isinstance(t, ast.Name)}
    names |= {n.attr for n in ast.walk(cls) if isinstance(n, ast.Attribute) and isinstance(n.ctx, ast.Store)
              and isinstance(n.value, ast.Name) and n.value.id == "self"}
    return {n for n in names if private(n)}


def violations(source: str) -> list[str]:
    """``line: what`` for each underscored name read across an object or module boundary."""
    tree = ast.parse(source)
    inside = {}  # attribute node -> the underscored names of the classes around it
    for cls in (n for n in ast.walk(tree) if isinstance(n, ast.ClassDef)):
        names = own(cls)
        for n in ast.walk(cls):
            inside[n] = inside.get(n, set()) | names
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and private(node.attr):
            if not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")) \
                    and node.attr not in inside.get(node, ()):
                out.append(f"{node.lineno}: {ast.unparse(node)}")
        elif isinstance(node, ast.ImportFrom):
            out += [f"{node.lineno}: from {node.module} import {a.name}" for a in node.names if private(a.name)]
            if node.module and node.module.startswith("flexlink") and any(map(private, node.module.split("."))):
                out.append(f"{node.lineno}: from {node.module}")
        elif isinstance(node, ast.Import):
            out += [f"{node.lineno}: import {a.name}" for a in node.names
                    if a.name.startswith("flexlink") and any(map(private, a.name.split(".")))]
    return out


def test_the_walk_finds_each_kind_of_violation():
    code = ("from flexlink.loop import _x\nimport flexlink._y\nexp._step = 1\nself._ok = exp.__dict__\n"
            "class A:\n  _n = 0\n  def f(cls, other):\n    cls._ok, other._n, other._m\n")
    assert violations(code) == ["1: from flexlink.loop import _x", "2: import flexlink._y", "3: exp._step",
                                "8: other._m"]


# the standard library's, read on purpose: os._exit is its documented exit without unwinding;
# ProcessPoolExecutor has no public way to stop its workers before Python 3.14 (terminate_workers)
STANDARD_LIBRARY = {"os._exit", "pool._processes"}


def test_no_module_reads_another_modules_underscored_names():
    found = [f"{path.relative_to(PACKAGE.parent)}:{line}" for path in sorted(PACKAGE.rglob("*.py"))
             for line in violations(path.read_text()) if line.split(": ", 1)[1] not in STANDARD_LIBRARY]
    assert not found, "underscored names read across a boundary:\n" + "\n".join(found)

"""The shape of the package (fmu_src/subcontact), read from its source with ast: no module over 600 lines,
no function over 100 lines, no import cycle between modules, no import of another module's private name.

Each test lists every violation it finds (file, line, what), so that one run says all that is left.

Imports: every import counts, at module level or inside a function (a lazy import breaks a cycle at import
time, not in the design), except those under ``if TYPE_CHECKING:`` (annotations only). An import of a
module's own ancestor package (``from . import __version__``) is not an edge: Python always initializes a
package before its modules. A private name is one with a single leading underscore; a module may use its
own, and a package's private submodule (``cosim/_executor.py``) may be imported within that package.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass, field
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "fmu_src" / "subcontact"
MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 100


def _module_name(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


@dataclass
class Module:
    name: str
    path: Path
    tree: ast.Module
    lines: int
    is_package: bool
    #: (line, imported module) for every import of one of our modules
    imports: list[tuple[int, str]] = field(default_factory=list)
    #: (line, description) of every use of another module's private name
    private_uses: list[tuple[int, str]] = field(default_factory=list)


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    """ids of the nodes under ``if TYPE_CHECKING:`` (or ``if typing.TYPE_CHECKING:``)."""
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If):
            t = node.test
            if (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
                    isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING"):
                for child in node.body:
                    skip.update(id(n) for n in ast.walk(child))
    return skip


#: the package's compiled extension modules (Cython .pyx: the C kernels' bindings): modules too, though
#: there is no Python source to scan
_COMPILED = frozenset(_module_name(p) for p in PKG.rglob("*.pyx"))


def _load() -> dict[str, Module]:
    mods: dict[str, Module] = {}
    for path in sorted(PKG.rglob("*.py")):
        if "__pycache__" in path.parts:
            continue
        text = path.read_text()
        mods[_module_name(path)] = Module(_module_name(path), path, ast.parse(text, str(path)),
                                          len(text.splitlines()), path.name == "__init__.py")
    for mod in mods.values():
        _scan_imports(mod, mods)
    return mods


def _resolve(mod: Module, node: ast.ImportFrom) -> str:
    """The absolute module a ``from X import ...`` names."""
    if node.level == 0:
        return node.module or ""
    base = mod.name.split(".")
    if not mod.is_package:
        base = base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _private_module_outside_its_package(importer: str, target: str) -> bool:
    """``target`` has a private component whose package ``importer`` is not in."""
    parts = target.split(".")
    for i, part in enumerate(parts):
        if _is_private(part):
            package = ".".join(parts[:i])
            return not (importer == package or importer.startswith(package + "."))
    return False


def _scan_imports(mod: Module, mods: dict[str, Module]) -> None:
    skip = _type_checking_nodes(mod.tree)
    bound: dict[str, str] = {}        # local name -> our module it is bound to
    for node in ast.walk(mod.tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "subcontact" and a.name in mods:
                    mod.imports.append((node.lineno, a.name))
                    if a.asname:
                        bound[a.asname] = a.name
        elif isinstance(node, ast.ImportFrom):
            src = _resolve(mod, node)
            if src.split(".")[0] != "subcontact":
                continue
            for a in node.names:
                sub = f"{src}.{a.name}"
                if sub in mods or sub in _COMPILED:   # a module: from . import registry
                    if sub in mods:
                        mod.imports.append((node.lineno, sub))
                    bound[a.asname or a.name] = sub
                    if _private_module_outside_its_package(mod.name, sub):
                        mod.private_uses.append((node.lineno, f"imports private module {sub}"))
                    continue
                if src in mods:
                    mod.imports.append((node.lineno, src))
                if _is_private(a.name) and src != mod.name:
                    mod.private_uses.append((node.lineno, f"imports private name {a.name} from {src}"))
            if src in mods and _private_module_outside_its_package(mod.name, src):
                mod.private_uses.append((node.lineno, f"imports from private module {src}"))
    for node in ast.walk(mod.tree):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in bound
                and _is_private(node.attr) and bound[node.value.id] != mod.name):
            mod.private_uses.append((node.lineno, f"uses private name {bound[node.value.id]}.{node.attr}"))


MODULES = _load()


def _rel(mod: Module) -> str:
    return mod.path.relative_to(PKG.parents[1]).as_posix()


def test_the_scan_sees_the_package():
    """The checks below look at real code: the package's modules and their imports are found."""
    assert len(MODULES) > 40
    assert "subcontact.registry" in MODULES and "subcontact.core.plant" in MODULES
    assert ("subcontact.registry" in {t for _, t in MODULES["subcontact.build"].imports})
    assert all(not t.startswith("subcontact.cosim") for m in MODULES.values() if m.name.startswith("subcontact.core.")
               for _, t in m.imports), "the core imports the master"


def test_no_module_over_600_lines():
    long = [f"{_rel(m)}: {m.lines} lines (limit {MAX_MODULE_LINES})"
            for m in sorted(MODULES.values(), key=lambda m: -m.lines) if m.lines > MAX_MODULE_LINES]
    assert not long, "modules over the limit:\n  " + "\n  ".join(long)


def _functions(tree: ast.AST, prefix: str = ""):
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield f"{prefix}{node.name}", node
            yield from _functions(node, f"{prefix}{node.name}.")
        elif isinstance(node, ast.ClassDef):
            yield from _functions(node, f"{prefix}{node.name}.")
        else:
            yield from _functions(node, prefix)


def test_no_function_over_100_lines():
    long = []
    for m in MODULES.values():
        for qual, node in _functions(m.tree):
            n = node.end_lineno - node.lineno + 1
            if n > MAX_FUNCTION_LINES:
                long.append((n, f"{_rel(m)}:{node.lineno}: {qual}: {n} lines (limit {MAX_FUNCTION_LINES})"))
    assert not long, "functions over the limit:\n  " + "\n  ".join(t for _, t in sorted(long, reverse=True))


def _graph() -> dict[str, dict[str, int]]:
    """module -> {imported module: first line}, without edges to the module's own ancestors."""
    g: dict[str, dict[str, int]] = {name: {} for name in MODULES}
    for m in MODULES.values():
        for line, target in m.imports:
            if target == m.name or m.name.startswith(target + "."):
                continue
            g[m.name].setdefault(target, line)
    return g


def _cycles(g: dict[str, dict[str, int]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each as one cycle through it."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    comps: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in g[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(sorted(comp))

    for v in sorted(g):
        if v not in index:
            visit(v)
    cycles = []
    for comp in comps:            # a shortest cycle through the component's first module
        members, start = set(comp), comp[0]
        prev: dict[str, str | None] = {start: None}
        frontier, found = [start], None
        while frontier and found is None:
            nxt = []
            for v in frontier:
                for w in sorted(g[v]):
                    if w == start:
                        found = v
                        break
                    if w in members and w not in prev:
                        prev[w] = v
                        nxt.append(w)
                if found:
                    break
            frontier = nxt
        path = [start]
        v = found
        while v is not None and v != start:
            path.insert(1, v)
            v = prev[v]
        cycles.append(path + [start])
    return cycles


def test_cycle_finder_finds_a_known_cycle():
    g = {"a": {"b": 1}, "b": {"c": 2}, "c": {"a": 3}, "d": {"a": 4}}
    assert _cycles(g) == [["a", "b", "c", "a"]]
    assert _cycles({"a": {"b": 1}, "b": {}}) == []


def test_no_import_cycle_between_modules():
    g = _graph()
    report = []
    for cycle in _cycles(g):
        steps = [f"{MODULES[a].path.relative_to(PKG.parents[1]).as_posix()}:{g[a][b]} imports {b}"
                 for a, b in zip(cycle, cycle[1:])]
        report.append(" -> ".join(cycle) + "\n    " + "\n    ".join(steps))
    assert not report, "import cycles:\n  " + "\n  ".join(report)


@pytest.mark.parametrize("code,expected", [
    ("from .x import _p\n", ["imports private name _p from subcontact.x"]),
    ("from . import x\nx._p()\n", ["uses private name subcontact.x._p"]),
    ("from .x import public, __version__\n", []),
])
def test_private_name_finder(tmp_path, code, expected):
    mods = {"subcontact.x": Module("subcontact.x", tmp_path / "x.py", ast.parse(""), 0, False)}
    mod = Module("subcontact.y", tmp_path / "y.py", ast.parse(code), 2, False)
    mods[mod.name] = mod
    _scan_imports(mod, mods)
    assert [d for _, d in mod.private_uses] == expected


def test_no_import_of_another_modules_private_name():
    uses = [f"{_rel(m)}:{line}: {what}" for m in MODULES.values() for line, what in sorted(m.private_uses)]
    assert not uses, "private names used from another module:\n  " + "\n  ".join(uses)

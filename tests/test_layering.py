"""The package's layering (DESIGN §6), read from the sources with :mod:`ast`.

* nothing in the package imports the command line (``refstate_dfm.cli``) except
  ``__main__.py``;
* the library layers (model, equations, constitutive, discretization, solvers, initialization,
  io, grids, geometry, and every other module below the command line and the study harness)
  never import ``refstate_dfm.studies`` or ``refstate_dfm.cli``, not even inside a function;
* the module-level imports (those that run when a module is imported: the top of the file and
  top-level ``if``/``try``/``with`` blocks, not function bodies, ``if TYPE_CHECKING:`` or
  ``if __name__ == "__main__":``) form no cycle.

An edge of the import graph goes to the module an import statement names: ``from .a import b``
is an edge to ``a`` (or to ``a.b`` when ``b`` is a submodule), ``import refstate_dfm.a.b`` an
edge to ``a.b``. The implicit imports of parent packages (Python runs ``refstate_dfm/__init__.py``
before any submodule) are not edges: a package's ``__init__`` that re-exports its submodules is
not a cycle.
"""
from __future__ import annotations

import ast
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

PACKAGE = "refstate_dfm"
SRC = Path(__file__).resolve().parents[1] / "src" / PACKAGE

#: the lower layers (DESIGN §6) that must never import the study harness or the command line
LOWER_LAYERS = ("model", "equations", "constitutive", "discretization", "solvers", "initialization",
                "io", "grids", "geometry")
#: modules allowed to import the command line
CLI_IMPORTERS = {f"{PACKAGE}.cli", f"{PACKAGE}.__main__"}
ABOVE = ("cli", "__main__", "studies")  # the command line and the study harness


@dataclass(frozen=True)
class Import:
    """One import of a package module: importer, imported module, line, module level or not."""

    importer: str
    target: str
    line: int
    module_level: bool

    def where(self) -> str:
        return f"{self.importer} (line {self.line}) imports {self.target}"


def module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def source_modules() -> dict[str, Path]:
    """Every module of the package: dotted name -> file."""
    return {module_name(p): p for p in sorted(SRC.rglob("*.py"))}


MODULES = source_modules()


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _is_main_guard(test: ast.expr) -> bool:
    return (isinstance(test, ast.Compare) and isinstance(test.left, ast.Name) and test.left.id == "__name__"
            and any(isinstance(c, ast.Constant) and c.value == "__main__" for c in test.comparators))


def _statements(body: list[ast.stmt], module_level: bool) -> Iterator[tuple[ast.stmt, bool]]:
    """Every statement of ``body`` (recursively) and whether it runs when the module is imported."""
    for node in body:
        yield node, module_level
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield from _statements(node.body, False)
        elif isinstance(node, ast.If):
            lazy = _is_type_checking(node.test) or _is_main_guard(node.test)
            yield from _statements(node.body, module_level and not lazy)
            yield from _statements(node.orelse, module_level and not _is_type_checking(node.test))
        else:
            for name in ("body", "orelse", "finalbody", "handlers", "cases"):
                for child in getattr(node, name, None) or []:
                    if isinstance(child, ast.stmt):
                        yield from _statements([child], module_level)
                    else:  # except handlers, match cases
                        yield from _statements(child.body, module_level)


def _resolve(importer: str, path: Path, node: ast.ImportFrom) -> str:
    """The absolute module name of ``from <node.module> import ...`` in ``importer``."""
    if node.level == 0:
        return node.module or ""
    package = importer.split(".") if path.name == "__init__.py" else importer.split(".")[:-1]
    base = package[: len(package) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def imports_of(name: str, path: Path) -> list[Import]:
    """The imports of package modules in module ``name``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found: list[Import] = []
    for node, module_level in _statements(tree.body, True):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(name, path, node)
            subs = [f"{base}.{a.name}" for a in node.names if f"{base}.{a.name}" in MODULES]
            targets = subs + ([base] if len(subs) < len(node.names) else [])
        for target in targets:
            if target == PACKAGE or target.startswith(PACKAGE + "."):
                found.append(Import(name, target, node.lineno, module_level))
    return found


IMPORTS = {name: imports_of(name, path) for name, path in MODULES.items()}


def _in(module: str, layer: str) -> bool:
    full = f"{PACKAGE}.{layer}"
    return module == full or module.startswith(full + ".")


def _lower(module: str) -> bool:
    return module != PACKAGE and not any(_in(module, layer) for layer in ABOVE)


def test_sources_are_found() -> None:
    assert f"{PACKAGE}.cli" in MODULES and f"{PACKAGE}.model" in MODULES
    assert any(i.target == f"{PACKAGE}.cli" for i in IMPORTS[f"{PACKAGE}.__main__"])  # the parser sees imports
    assert any(i.target.startswith(f"{PACKAGE}.studies") and not i.module_level
               for i in IMPORTS[f"{PACKAGE}.cli"])  # ... also inside functions


def test_only_the_entry_points_import_the_cli() -> None:
    bad = [i.where() for imports in IMPORTS.values() for i in imports
           if _in(i.target, "cli") and i.importer not in CLI_IMPORTERS]
    assert not bad, "the command line is imported by:\n  " + "\n  ".join(bad)


@pytest.mark.parametrize("layer", LOWER_LAYERS)
def test_lower_layer_does_not_import_studies_or_cli(layer: str) -> None:
    modules = [m for m in MODULES if _in(m, layer)]
    assert modules, f"no module {PACKAGE}.{layer} (DESIGN §6 layout)"
    bad = [i.where() for m in modules for i in IMPORTS[m] if _in(i.target, "studies") or _in(i.target, "cli")]
    assert not bad, f"{layer} imports the study harness or the command line:\n  " + "\n  ".join(bad)


def test_no_library_module_imports_studies_or_cli() -> None:
    """The rest of the library (scene, data, meshing, ad, presets, verification, ...) too."""
    bad = [i.where() for m in MODULES if _lower(m) or m == PACKAGE for i in IMPORTS[m]
           if _in(i.target, "studies") or _in(i.target, "cli")]
    assert not bad, "library modules import the study harness or the command line:\n  " + "\n  ".join(bad)


def import_graph() -> dict[str, dict[str, int]]:
    """Module-level import graph: importer -> {imported module: line}."""
    graph: dict[str, dict[str, int]] = {m: {} for m in MODULES}
    for m, imports in IMPORTS.items():
        for i in imports:
            if i.module_level and i.target in MODULES and i.target != m:
                graph[m].setdefault(i.target, i.line)
    return graph


def find_cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """One cycle (``[a, b, ..., a]``) per strongly connected component with more than one module
    (Tarjan's algorithm, iterative), each rotated to start at its smallest name."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[set[str]] = []
    counter = 0
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = set()
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.add(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    components.append(comp)
    cycles = []
    for comp in components:
        start = min(comp)
        # breadth-first search inside the component for the shortest way back to start
        parent: dict[str, str] = {}
        frontier, seen, end = [start], {start}, None
        while frontier and end is None:
            nxt = []
            for v in frontier:
                for w in sorted(graph[v]):
                    if w == start:
                        end = v
                        break
                    if w in comp and w not in seen:
                        seen.add(w)
                        parent[w] = v
                        nxt.append(w)
                if end is not None:
                    break
            frontier = nxt
        path = [end]
        while path[-1] != start:
            path.append(parent[path[-1]])
        cycles.append([*reversed(path), start])
    return sorted(cycles)


def describe(cycle: list[str], graph: dict[str, dict[str, int]]) -> str:
    short = [c.removeprefix(PACKAGE + ".") for c in cycle]
    steps = [f"{a} (line {graph[cycle[k]][cycle[k + 1]]})" for k, a in enumerate(short[:-1])]
    return " -> ".join([*steps, short[-1]])


def test_find_cycles_reports_a_cycle() -> None:
    graph = {"a": {"b": 1}, "b": {"c": 2}, "c": {"a": 3, "d": 4}, "d": {}, "e": {"e": 1}}
    assert find_cycles(graph) == [["a", "b", "c", "a"]]
    assert describe(["a", "b", "a"], {"a": {"b": 3}, "b": {"a": 7}}) == "a (line 3) -> b (line 7) -> a"
    assert find_cycles({"x": {"y": 1}, "y": {}}) == []


def test_no_module_level_import_cycle() -> None:
    graph = import_graph()
    cycles = find_cycles(graph)
    assert not cycles, "module-level import cycles:\n  " + "\n  ".join(describe(c, graph) for c in cycles)


# ----------------------------------------------------------------------------- one error hierarchy
ERRORS = [  # (module, class, InputError or NumericalError, built-in bases kept from before)
    ("scene", "SceneError", "InputError", (ValueError,)),
    ("data", "DataError", "InputError", (ValueError, RuntimeError)),
    ("geometry.network", "NetworkError", "InputError", (ValueError,)),
    ("geometry.mesher", "MeshError", "InputError", (ValueError, RuntimeError)),
    ("grids.grid", "GridError", "InputError", (ValueError,)),
    ("discretization.errors", "DiscretizationError", "InputError", (ValueError,)),
    ("discretization.errors", "BoundaryConditionError", "InputError", (ValueError,)),
    ("equations.mechanics", "MechanicsSetupError", "InputError", (ValueError,)),
    ("initialization.fixed_point", "InitializationError", "InputError", (ValueError,)),
    ("studies", "StudyError", "InputError", (ValueError,)),
    ("cli", "CLIError", "InputError", (ValueError,)),
    ("solvers.newton", "NewtonError", "NumericalError", (RuntimeError,)),
    ("solvers.linear", "LinearSolverError", "NumericalError", (RuntimeError,)),
    ("solvers.timestepping", "TimeSteppingError", "NumericalError", (RuntimeError,)),
]


@pytest.mark.parametrize("module, name, base, builtins", ERRORS, ids=[e[1] for e in ERRORS])
def test_error_hierarchy(module: str, name: str, base: str, builtins: tuple[type, ...]) -> None:
    import importlib

    import refstate_dfm
    from refstate_dfm import errors

    assert refstate_dfm.RefstateError is errors.RefstateError
    assert issubclass(errors.InputError, ValueError) and issubclass(errors.NumericalError, RuntimeError)
    assert not issubclass(errors.InputError, errors.NumericalError)
    cls = getattr(importlib.import_module(f"{PACKAGE}.{module}"), name)
    assert issubclass(cls, getattr(errors, base)) and issubclass(cls, errors.RefstateError)
    assert all(issubclass(cls, b) for b in builtins)  # existing `except ValueError:` keep working
    other = "NumericalError" if base == "InputError" else "InputError"
    assert not issubclass(cls, getattr(errors, other))


def test_errors_module_imports_nothing_of_the_package() -> None:
    assert not IMPORTS[f"{PACKAGE}.errors"]

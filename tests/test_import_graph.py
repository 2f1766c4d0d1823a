"""No import cycle among the modules of `harness/`, function-local imports included.

The graph has one node per module of the package (a package's `__init__.py` is the module named by
the package) and an edge for every `import` and `from ... import` anywhere in a module's syntax
tree: at the top, inside functions, under `if TYPE_CHECKING`. `from harness.grids import build`
is an edge to the module harness.grids.build where that is a module, else to the package
harness.grids (a name defined in its `__init__`); relative imports are resolved against the
importing module's package.

Package-init edges count where they can run code: importing harness.grids.x first runs the
`__init__.py` of every package above it that has not started yet, so an import of a module in
another package is also an edge to that package's `__init__` (and its parents'). The packages that
enclose the importing module are left out: their `__init__` has started before the importer ran,
so an import cannot run it again, and a name read from it (`from harness.scenes import
load_scene`) is an edge of its own. With that rule a cycle in the graph is a chain of modules each
of which can start the next while still being initialised, which is what a circular import is.
"""

from __future__ import annotations

import ast
import itertools
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "harness"


def module_names(root: Path, package: str) -> dict[str, Path]:
    """Every module of `package` under `root` by dotted name; a package's `__init__.py` by the package's."""
    out = {}
    for path in sorted((root / package).rglob("*.py")):
        parts = list(path.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _parents(module: str) -> list[str]:
    """The packages above a module: harness.grids.build -> [harness, harness.grids]."""
    parts = module.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts))]


def imported_modules(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The modules of `modules` that module `name` (file `path`) imports anywhere in its source."""
    is_package = path.name == "__init__.py"
    package = name if is_package else name.rpartition(".")[0]
    targets: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module or ""
            for alias in node.names:
                sub = f"{source}.{alias.name}"
                targets.add(sub if sub in modules else source)
    edges = set()
    enclosing = {name, *_parents(name)}
    for target in targets:
        while target and target not in modules:  # `import harness.x.y` of a name inside a module
            target = target.rpartition(".")[0]
        if target and target != name:
            edges.add(target)
            edges.update(m for m in _parents(target) if m in modules and m not in enclosing)
    return edges


def import_graph(root: Path = ROOT, package: str = PACKAGE) -> dict[str, set[str]]:
    modules = module_names(root, package)
    return {name: imported_modules(name, path, modules) for name, path in modules.items()}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of `graph` as [a, b, ..., a], or None: depth-first search with a colour per node."""
    state: dict[str, int] = {}  # 1: on the current path, 2: finished
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return [*path[path.index(nxt) :], nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def test_harness_has_no_import_cycle():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle or [])


def test_the_graph_sees_function_local_relative_and_package_imports(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("from pkg.sub import b\n")
    (pkg / "sub" / "a.py").write_text("def f():\n    from . import b\n    from ..c import name\n")
    (pkg / "sub" / "b.py").write_text("import pkg.c\nfrom pkg.sub import thing\n")
    (pkg / "c.py").write_text("")
    (pkg / "d.py").write_text("import pkg.sub.a\n")
    graph = import_graph(tmp_path, "pkg")
    assert graph["pkg.sub.a"] == {"pkg.sub.b", "pkg.c"}  # its enclosing packages have started already
    assert graph["pkg.sub.b"] == {"pkg.c", "pkg.sub"}  # a name of the package's __init__
    assert graph["pkg.sub"] == {"pkg.sub.b"}
    assert graph["pkg.d"] == {"pkg.sub", "pkg.sub.a"}  # the import runs pkg/sub/__init__.py first
    assert find_cycle(graph) == ["pkg.sub", "pkg.sub.b", "pkg.sub"]


@pytest.mark.parametrize(
    ("graph", "cyclic"),
    [
        ({"a": {"b"}, "b": {"c"}, "c": set()}, False),
        ({"a": {"b", "c"}, "b": {"c"}, "c": set()}, False),  # a diamond is no cycle
        ({"a": {"b"}, "b": {"c"}, "c": {"a"}}, True),
        ({"a": {"a"}}, True),
        ({"x": set(), "a": {"b"}, "b": {"d"}, "d": {"b"}}, True),
    ],
)
def test_find_cycle(graph, cyclic):
    cycle = find_cycle(graph)
    assert (cycle is not None) == cyclic
    if cycle:
        assert cycle[0] == cycle[-1] and all(b in graph[a] for a, b in itertools.pairwise(cycle))

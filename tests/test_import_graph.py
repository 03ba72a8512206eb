"""The import graph of ``nrp_core``: layered (no import cycles) and free of Blender.

Every module of the package is parsed with :mod:`ast` (nothing is imported), and each of its
imports of another ``nrp_core`` module becomes an edge, wherever the import statement stands:
at module level, inside a function, under ``if TYPE_CHECKING``. Relative imports are resolved;
``from pkg import name`` is an edge to the submodule ``pkg.name`` when that is a module, else
to ``pkg`` itself (its ``__init__``). A cycle is a strongly connected component of more than
one module, or a module importing itself.

Imports inside functions hide cycles from Python (the circle only closes at call time), so
they are kept for packages that are optional or slow to load and for the command line's
commands, each loaded when it runs; :data:`LAZY_NRP_IMPORTERS` lists the modules that load
other ``nrp_core`` modules that way.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import nrp_core

PACKAGE_DIR = Path(nrp_core.__file__).resolve().parent

#: Top-level names ``nrp_core`` must never import: it runs without Blender.
FORBIDDEN_TOP_LEVEL = ("bpy", "bmesh", "mathutils", "nrp_addon")

#: Modules allowed to import other ``nrp_core`` modules inside functions, and why.
LAZY_NRP_IMPORTERS = {
    "nrp_core.commands": "each CLI command loads the library code it runs only when it runs",
    "nrp_core.batch.worker": "a batch worker process loads the matching code of the job it runs",
    "nrp_core.descriptors._shot_numba": "the numba kernel module compiles on import; loaded only with numba",
}


@dataclass(frozen=True)
class ImportEdge:
    """One import of module ``target`` by ``source`` at ``line``; ``in_function``: inside a def."""

    source: str
    target: str
    line: int
    in_function: bool


def package_modules(package_dir: Path = PACKAGE_DIR) -> dict[str, Path]:
    """Dotted module name -> file, for every ``.py`` file under ``package_dir`` (packages by ``__init__``)."""
    root = package_dir.parent
    modules = {}
    for path in sorted(package_dir.rglob("*.py")):
        parts = list(path.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        modules[".".join(parts)] = path
    return modules


def _function_level_nodes(tree: ast.AST) -> set[int]:
    """``id`` of every import statement that stands inside a function or method."""
    inside = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            inside.update(id(sub) for sub in ast.walk(node) if isinstance(sub, (ast.Import, ast.ImportFrom)))
    return inside


def imported_names(name: str, path: Path, modules: dict[str, Path]) -> list[tuple[str, int, bool]]:
    """``(imported dotted name, line, in_function)`` for every import in module ``name``, relative ones
    resolved; ``from pkg import x`` gives ``pkg.x`` when that is a module of ``modules``, else ``pkg``."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    in_function = _function_level_nodes(tree)
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(alias.name, node.lineno, id(node) in in_function) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                origin = ".".join(base + ([node.module] if node.module else []))
            else:
                origin = node.module or ""
            for alias in node.names:
                sub = f"{origin}.{alias.name}"
                found.append((sub if sub in modules else origin, node.lineno, id(node) in in_function))
    return found


def import_graph(modules: dict[str, Path] | None = None) -> dict[str, list[ImportEdge]]:
    """Module -> its imports of other ``nrp_core`` modules (at any level), one edge per import."""
    modules = package_modules() if modules is None else modules
    graph: dict[str, list[ImportEdge]] = {}
    for name, path in modules.items():
        edges = []
        for target, line, in_function in imported_names(name, path, modules):
            while target and target not in modules and target.startswith("nrp_core."):
                target = target.rpartition(".")[0]  # `import nrp_core.a.b.attr` style: the module part
            if target in modules:
                edges.append(ImportEdge(name, target, line, in_function))
        graph[name] = sorted(set(edges), key=lambda e: (e.line, e.target))
    return graph


def strongly_connected_components(graph: dict[str, list[ImportEdge]]) -> list[list[str]]:
    """Tarjan's strongly connected components of the module graph (iterative), each sorted."""
    succ = {m: sorted({e.target for e in edges}) for m, edges in graph.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components = []
    for root in sorted(succ):
        if root in index:
            continue
        work = [(root, 0)]
        while work:
            v, i = work.pop()
            if i == 0:
                index[v] = low[v] = len(index)
                stack.append(v)
                on_stack.add(v)
            for j in range(i, len(succ[v])):
                w = succ[v][j]
                if w not in index:
                    work.append((v, j + 1))
                    work.append((w, 0))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    components.append(sorted(comp))
                if work:
                    parent = work[-1][0]
                    low[parent] = min(low[parent], low[v])
    return components


def import_cycles(graph: dict[str, list[ImportEdge]]) -> list[list[str]]:
    """The cycles: components of more than one module, and modules that import themselves."""
    return [c for c in strongly_connected_components(graph) if len(c) > 1 or any(e.target == c[0] for e in graph[c[0]])]


def describe_cycle(component: list[str], graph: dict[str, list[ImportEdge]]) -> str:
    """The component's modules and the imports that join them (``module:line -> module``)."""
    inside = set(component)
    lines = [f"cycle of {len(component)} modules: {', '.join(component)}"]
    for m in component:
        for e in graph[m]:
            if e.target in inside:
                lines.append(f"    {e.source}:{e.line} -> {e.target}{'  (inside a function)' if e.in_function else ''}")
    return "\n".join(lines)


def test_graph_sees_the_package():
    graph = import_graph()
    assert "nrp_core.fmaps.partial" in graph and "nrp_core.mesh.shape" in graph
    targets = {e.target for e in graph["nrp_core.fmaps.partial"]}
    assert "nrp_core.mesh.shape" in targets  # an absolute module-level import is an edge


def test_cycle_finder_on_a_known_graph():
    def edges(src, *dst):
        return [ImportEdge(src, d, 1, False) for d in dst]

    graph = {"a": edges("a", "b"), "b": edges("b", "c"), "c": edges("c", "a", "d"), "d": [], "e": edges("e", "e")}
    assert import_cycles(graph) == [["a", "b", "c"], ["e"]]


def test_relative_and_function_level_imports_are_edges(tmp_path):
    pkg = tmp_path / "nrp_core"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "a.py").write_text("def f():\n    from . import b\n    from ..top import x\n")
    (pkg / "sub" / "b.py").write_text("from nrp_core.sub import a\n")
    (pkg / "top.py").write_text("from nrp_core.sub import helper\n")
    graph = import_graph(package_modules(pkg))
    assert {(e.target, e.in_function) for e in graph["nrp_core.sub.a"]} == {
        ("nrp_core.sub.b", True),
        ("nrp_core.top", True),
    }
    assert [e.target for e in graph["nrp_core.top"]] == ["nrp_core.sub"]  # a name of the package: its __init__
    assert import_cycles(graph) == [["nrp_core.sub.a", "nrp_core.sub.b"]]


def test_no_import_cycles():
    graph = import_graph()
    cycles = import_cycles(graph)
    assert not cycles, "nrp_core modules import each other in a circle:\n" + "\n".join(
        describe_cycle(c, graph) for c in cycles
    )


def test_never_imports_blender_or_the_addon():
    modules = package_modules()
    bad = [
        f"{name}:{line} imports {target}"
        for name, path in modules.items()
        for target, line, _ in imported_names(name, path, modules)
        if target.split(".")[0] in FORBIDDEN_TOP_LEVEL
    ]
    assert not bad, "nrp_core must run without Blender:\n" + "\n".join(bad)


def _is_listed(module: str, listing: dict[str, str]) -> bool:
    return any(module == m or module.startswith(m + ".") for m in listing)


def test_function_level_nrp_imports_only_where_loading_is_deliberately_lazy():
    graph = import_graph()
    lazy = [
        f"{e.source}:{e.line} -> {e.target}"
        for edges in graph.values()
        for e in edges
        if e.in_function and not _is_listed(e.source, LAZY_NRP_IMPORTERS)
    ]
    assert not lazy, (
        "imports of nrp_core modules inside functions (move them to module level; a cycle that "
        "appears then needs a lower module for what both sides share):\n" + "\n".join(lazy)
    )

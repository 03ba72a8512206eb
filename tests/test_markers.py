"""Guard: every test that reads ../shared/data carries the ``data`` marker and every test that
needs bpy the ``blender`` marker, so ``-m "not data"`` / ``-m "not blender"`` really leave them out.

Each tests/test_*.py is read as source (AST, no import): a test needs the data when it, a fixture
it uses or a module-level helper it calls names ``data_dir``, ``shared_data_dir``,
``find_shared_data`` or ``"NRP_DATA_DIR"``; it needs bpy when its module imports bpy (or
blender_helpers / bundled_blender) or it, a fixture or a helper imports them, calls
``importorskip("bpy")`` or ``find_blender_ext()`` (the tool in the bpy wheel), or uses the
``addon`` / ``scene`` fixtures. Such a test must be marked: by a decorator, by the module's ``pytestmark``, or by conftest's automatic
rule (the fixtures in ``conftest.DATA_FIXTURES`` / ``BLENDER_FIXTURES``, a module importing bpy at
its top). Whether a test is fast (and stays in the quick loop) is not checked here.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass, field
from pathlib import Path

from conftest import BLENDER_FIXTURES, DATA_FIXTURES

TESTS = Path(__file__).resolve().parent
DATA_NAMES = frozenset({"data_dir", "shared_data_dir", "find_shared_data"})
DATA_STRINGS = ("NRP_DATA_DIR",)
BLENDER_MODULES = frozenset({"bpy", "blender_helpers", "bundled_blender"})
BLENDER_NAMES = frozenset({"find_blender_ext"})  # called without arguments


@dataclass
class Node:
    """One module-level function (test, fixture or helper) or assigned name: what it needs itself
    and which other module-level names / fixtures it refers to."""

    needs: set[str] = field(default_factory=set)
    refs: set[str] = field(default_factory=set)
    params: set[str] = field(default_factory=set)
    marks: set[str] = field(default_factory=set)
    is_fixture: bool = False


def _mark_names(expr: ast.AST) -> set[str]:
    """Marker names in ``pytest.mark.X`` / ``pytest.mark.X(...)`` / lists of them; a parametrize
    case's ``pytest.param(..., marks=...)`` marks that case only and is not counted."""
    if isinstance(expr, ast.Call) and isinstance(expr.func, ast.Attribute) and expr.func.attr == "param":
        return set()
    out = (
        {expr.attr}
        if isinstance(expr, ast.Attribute) and isinstance(expr.value, ast.Attribute) and expr.value.attr == "mark"
        else set()
    )
    for child in ast.iter_child_nodes(expr):
        out |= _mark_names(child)
    return out


def _called_name(node: ast.AST) -> str | None:
    """``f`` for a call ``f(...)`` or ``x.f(...)``, else None."""
    if not isinstance(node, ast.Call):
        return None
    return getattr(node.func, "id", None) or getattr(node.func, "attr", None)


def _reads_data(node: ast.AST) -> bool:
    name = getattr(node, "id", None) or getattr(node, "attr", None) or getattr(node, "arg", None)
    if isinstance(node, (ast.Name, ast.Attribute, ast.arg)) and name in DATA_NAMES:
        return True
    return isinstance(node, ast.Constant) and isinstance(node.value, str) and any(s in node.value for s in DATA_STRINGS)


def _needs_bpy(node: ast.AST) -> bool:
    if isinstance(node, ast.Import):
        return any(a.name.split(".")[0] in BLENDER_MODULES for a in node.names)
    if isinstance(node, ast.ImportFrom):
        return (node.module or "").split(".")[0] in BLENDER_MODULES
    called = _called_name(node)
    if called in BLENDER_NAMES:
        return not node.args and not node.keywords  # the extension tool in the bpy wheel; an explicit path needs no bpy
    return called == "importorskip" and bool(node.args) and getattr(node.args[0], "value", None) == "bpy"


def _direct_needs(tree: ast.AST) -> set[str]:
    """``"data"`` / ``"blender"`` for the signs anywhere inside ``tree``."""
    nodes = list(ast.walk(tree))
    return ({"data"} if any(map(_reads_data, nodes)) else set()) | (
        {"blender"} if any(map(_needs_bpy, nodes)) else set()
    )


def _is_fixture(fn: ast.FunctionDef) -> bool:
    return any("fixture" in ast.unparse(d) for d in fn.decorator_list)


def _module_nodes(tree: ast.Module) -> tuple[dict[str, Node], set[str], set[str], bool]:
    """``(nodes by name, module-wide needs, pytestmark marker names, imports bpy at its top)``."""
    nodes: dict[str, Node] = {}
    module_needs: set[str] = set()
    module_marks: set[str] = set()
    top_bpy = False
    for stmt in tree.body:
        if isinstance(stmt, (ast.FunctionDef, ast.AsyncFunctionDef)):
            params = {a.arg for a in stmt.args.args + stmt.args.kwonlyargs}
            body_refs = {n.id for n in ast.walk(stmt) if isinstance(n, ast.Name)}
            blender_params = {"blender"} if params & BLENDER_FIXTURES else set()
            nodes[stmt.name] = Node(
                needs=_direct_needs(stmt) | blender_params,
                refs=body_refs | params,
                params=params,
                marks=set().union(*(_mark_names(d) for d in stmt.decorator_list)),
                is_fixture=_is_fixture(stmt),
            )
        elif isinstance(stmt, (ast.Assign, ast.AnnAssign)):
            targets = stmt.targets if isinstance(stmt, ast.Assign) else [stmt.target]
            names = {t.id for t in targets if isinstance(t, ast.Name)}
            if "pytestmark" in names:
                module_marks |= _mark_names(stmt.value) if stmt.value is not None else set()
                continue
            value_needs = _direct_needs(stmt)
            if "bpy" in names and "blender" in value_needs:  # bpy = pytest.importorskip("bpy")
                module_needs.add("blender")
                top_bpy = True
            for name in names:
                nodes[name] = Node(needs=value_needs, refs={n.id for n in ast.walk(stmt) if isinstance(n, ast.Name)})
        elif isinstance(stmt, (ast.Import, ast.ImportFrom)):
            needs = _direct_needs(stmt)
            module_needs |= needs
            if isinstance(stmt, ast.Import) and any(a.name == "bpy" for a in stmt.names):
                top_bpy = True
        elif isinstance(stmt, ast.ClassDef) and stmt.name.startswith("Test"):
            raise AssertionError(
                f"tests/test_markers.py reads module-level test functions only; class {stmt.name} needs support there"
            )
    return nodes, module_needs, module_marks, top_bpy


def _closure(nodes: dict[str, Node], start: str, via) -> set[str]:
    seen, todo = set(), [start]
    while todo:
        name = todo.pop()
        if name in seen or name not in nodes:
            continue
        seen.add(name)
        todo += sorted(via(nodes[name]))
    return seen


def unmarked_tests(path: Path) -> list[tuple[str, str]]:
    """``(test name, marker)`` for every test in ``path`` that needs a marker it does not get."""
    nodes, module_needs, module_marks, top_bpy = _module_nodes(ast.parse(path.read_text(), str(path)))
    missing = []
    for name, node in nodes.items():
        if not name.startswith("test") or node.is_fixture:
            continue
        reached = _closure(nodes, name, lambda n: n.refs)
        needs = set(module_needs).union(*(nodes[r].needs for r in reached))
        fixtures = _closure(nodes, name, lambda n, test=node: n.params if n.is_fixture or n is test else set())
        used = set().union(*(nodes[f].params for f in fixtures))
        automatic = ({"data"} if used & DATA_FIXTURES else set()) | (
            {"blender"} if used & BLENDER_FIXTURES or top_bpy else set()
        )
        for marker in sorted(needs - node.marks - module_marks - automatic):
            missing.append((name, marker))
    return missing


def _modules() -> list[Path]:
    return sorted(p for p in TESTS.glob("test_*.py") if p.name != Path(__file__).name)


def test_every_data_or_bpy_test_is_marked():
    missing = [f"{p.name}::{name} needs the '{m}' marker" for p in _modules() for name, m in unmarked_tests(p)]
    assert not missing, "Mark these tests (@pytest.mark.data / @pytest.mark.blender or pytestmark):\n" + "\n".join(
        missing
    )


def test_the_guard_sees_the_known_cases(tmp_path):
    """The guard is not vacuous: it flags an unmarked test reading the data through a helper or a
    fixture, or importing bpy in its body, and accepts the marked and the automatic forms."""
    src = tmp_path / "test_example.py"
    src.write_text(
        "import pytest\n"
        "from nrp_core import datasets\n\n"
        "def _root():\n    return datasets.find_shared_data('faust_r_5k')\n\n"
        "@pytest.fixture\ndef pairs():\n    return _root()\n\n"
        "def test_helper():\n    assert _root()\n\n"
        "def test_fixture(pairs):\n    assert pairs\n\n"
        "@pytest.mark.data\ndef test_marked(pairs):\n    assert pairs\n\n"
        "def test_automatic(data_dir):\n    assert data_dir\n\n"
        "def test_bpy_inside():\n    bpy = pytest.importorskip('bpy')\n    assert bpy\n\n"
        "def test_scene(scene):\n    assert scene\n\n"
        "def test_plain():\n    assert 1\n"
    )
    assert unmarked_tests(src) == [("test_helper", "data"), ("test_fixture", "data"), ("test_bpy_inside", "blender")]


def test_collected_items_carry_the_automatic_markers(request):
    """The items collected in this session: conftest's automatic rule reached them."""
    for item in request.session.items:
        fixtures = set(getattr(item, "fixturenames", ()))
        if fixtures & DATA_FIXTURES:
            assert item.get_closest_marker("data") is not None, item.nodeid
        if fixtures & BLENDER_FIXTURES:
            assert item.get_closest_marker("blender") is not None, item.nodeid


def test_markers_are_registered(pytestconfig):
    described = " ".join(pytestconfig.getini("markers"))
    for marker in ("data:", "blender:", "slow:"):
        assert marker in described, marker

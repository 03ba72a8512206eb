"""The add-on's task protocol (nrp_addon/tasks/), on the real bpy module.

``read`` hands the worker plain data only (no bpy object survives it); the modules of the
package import no one else's private names; the cache reaches nrp_core only through
``tasks.core_call.core_call``.
"""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from blender_helpers import add_mesh, planar_uv, select  # noqa: E402
from conftest import icosphere  # noqa: E402

pytestmark = pytest.mark.blender

TASKS_DIR = Path(__file__).resolve().parents[1] / "nrp_addon" / "tasks"
ADDON_DIR = TASKS_DIR.parent


def _bpy_values(value, path="data") -> list[str]:
    """Where in ``value`` (dataclasses, dicts, lists, tuples) a bpy object sits."""
    if isinstance(value, (bpy.types.bpy_struct, bpy.types.bpy_prop_collection)):
        return [path]
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return [p for f in dataclasses.fields(value) for p in _bpy_values(getattr(value, f.name), f"{path}.{f.name}")]
    if isinstance(value, dict):
        return [p for k, v in value.items() for p in _bpy_values(v, f"{path}[{k!r}]")]
    if isinstance(value, (list, tuple)):
        return [p for i, v in enumerate(value) for p in _bpy_values(v, f"{path}[{i}]")]
    return []


def _matched_pair():
    """A source and a reference, the source matched to the reference by the identity map."""
    from nrp_addon import mesh_io

    V, F = icosphere(2)
    src = add_mesh("Source", V, F)
    ref = add_mesh("Reference", V * [1.2, 1.0, 0.9], F, active=True)
    n = len(V)
    mesh_io.write_results(
        src,
        color=np.ones((n, 4)),
        match=np.arange(n),
        confidence=np.ones(n),
        part=np.zeros(n),
        partner=ref.name,
        method="test",
    )
    return src, ref


def test_read_keeps_no_bpy_object(scene):
    from nrp_addon.tasks.deform import DeformTask
    from nrp_addon.tasks.fields import ColorsTask
    from nrp_addon.tasks.match import MatchTask
    from nrp_addon.tasks.parts import FindPartsTask
    from nrp_addon.tasks.puzzle import SolvePuzzleTask
    from nrp_addon.tasks.uvs import UVsTask

    src, ref = _matched_pair()
    col = ref.data.color_attributes.new("Paint", "FLOAT_COLOR", "POINT")
    col.data.foreach_set("color", np.linspace(0, 1, len(ref.data.vertices) * 4, dtype=np.float32))
    planar_uv(ref)
    select([src, ref], active=ref)
    reads = {
        "match": MatchTask(mode="full").read(bpy.context),
        "parts": FindPartsTask(k=1).read(bpy.context),
        "puzzle": SolvePuzzleTask().read(bpy.context),
        "colours": ColorsTask(color_name="Paint").read(bpy.context),
        "uvs": UVsTask().read(bpy.context),
    }
    select([src], active=src)
    reads["deform"] = DeformTask().read(bpy.context)
    for name, data in reads.items():
        assert dataclasses.is_dataclass(data), name
        assert _bpy_values(data) == [], name


def _imported_names(path: Path) -> list[tuple[str, str]]:
    """``(module, name)`` of every ``from module import name`` in ``path``."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return [
        ("." * node.level + (node.module or ""), alias.name)
        for node in ast.walk(tree)
        if isinstance(node, ast.ImportFrom)
        for alias in node.names
    ]


def test_no_module_imports_another_modules_private_names():
    for path in sorted(ADDON_DIR.rglob("*.py")):
        private = [
            f"{mod}.{name}" for mod, name in _imported_names(path) if name.startswith("_") and name != "__future__"
        ]
        assert private == [], f"{path.relative_to(ADDON_DIR)} imports {private}"
        assert "mesh_io._" not in path.read_text(encoding="utf-8"), path.name


def test_the_cache_reaches_the_core_through_one_function():
    users = sorted(
        p.relative_to(ADDON_DIR).as_posix()
        for p in ADDON_DIR.rglob("*.py")
        if "cache_settings" in p.read_text(encoding="utf-8") or "ProcessJob(" in p.read_text(encoding="utf-8")
    )
    assert users == ["tasks/core_call.py"]

"""The Deformation Report operator (issue 10's Blender part), headless on the bpy module.

Exact cases: a unit sphere matched (identity map) to a copy scaled by 1.1 moved every
vertex by 0.1 radially; a rigidly moved copy moved nothing once aligned. Checked:
``nrp_displacement`` (FLOAT, POINT) holds those values, the heat-map colour attribute
exists, the panel's summary line and the tolerance verdict say it, and bad input
changes nothing.
"""

from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from blender_helpers import add_mesh, float32_exact, fresh_scene, scene_fingerprint, select  # noqa: E402
from conftest import icosphere  # noqa: E402

pytestmark = pytest.mark.blender


def _pair(W_of_V, match=None):
    from nrp_addon import mesh_io

    V, F = icosphere(2)
    V = float32_exact(V)
    src = add_mesh("Part", V, F)
    tgt = add_mesh("Scan", float32_exact(W_of_V(V)), F)
    n = len(V)
    match = np.arange(n) if match is None else match
    mesh_io.write_results(
        src,
        color=np.ones((n, 4)),
        match=match,
        confidence=np.ones(n),
        part=np.where(match >= 0, 0, -1),
        partner="Scan",
        method="test",
    )
    select([src], active=src)
    return src, tgt, V


def _values(ob, name, width=1):
    a = ob.data.attributes[name]
    buf = np.empty(len(a.data) * width, np.float32)
    a.data.foreach_get("color" if width == 4 else "value", buf)
    return buf.reshape(-1, width) if width > 1 else buf


def test_scaled_copy_moved_every_vertex_by_the_scale_change(scene):
    src, _, V = _pair(lambda V: 1.1 * V)
    assert bpy.ops.nrp.deform(align="none") == {"FINISHED"}
    a = src.data.attributes["nrp_displacement"]
    assert (a.data_type, a.domain, len(a.data)) == ("FLOAT", "POINT", len(V))
    d = _values(src, "nrp_displacement")
    assert np.allclose(d, 0.1 * np.linalg.norm(V, axis=1), atol=1e-5)
    c = src.data.color_attributes["nrp_deform_color"]
    assert (c.data_type, c.domain) == ("FLOAT_COLOR", "POINT")
    assert src.data.color_attributes.active_color_name == "nrp_deform_color"
    line = scene.nrp.last_deform_summary
    assert line.startswith("'Part': displacement mean 0.1") and "max 0.1" in line
    # a tolerance below the change: the verdict names how many vertices are over
    assert bpy.ops.nrp.deform(align="none", tolerance=0.05) == {"FINISHED"}
    assert f"tolerance 0.05: {len(V)} vertices over" in scene.nrp.last_deform_summary
    assert bpy.ops.nrp.deform(align="none", tolerance=0.2) == {"FINISHED"}
    assert scene.nrp.last_deform_summary.endswith("tolerance 0.2: passed")


def test_rigid_motion_is_aligned_away_and_colours_grow_with_displacement(scene):
    a = np.radians(40)
    R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])

    def bent(V):
        W = V.copy()
        W[:, 2] += 0.3 * np.clip(V[:, 0], 0, None) ** 2  # one side bends
        return W @ R.T + [3.0, -1.0, 0.5]

    src, _, V = _pair(lambda V: V @ R.T + [3.0, -1.0, 0.5])
    assert bpy.ops.nrp.deform(align="rigid") == {"FINISHED"}
    assert np.abs(_values(src, "nrp_displacement")).max() < 1e-4
    bpy.data.objects.remove(bpy.data.objects["Scan"])
    bpy.data.objects.remove(bpy.data.objects["Part"])
    src, _, V = _pair(bent)
    assert bpy.ops.nrp.deform(align="rigid") == {"FINISHED"}
    d = _values(src, "nrp_displacement")
    moved = V[:, 0] > 0.5
    assert d[moved].mean() > 5 * d[V[:, 0] < -0.5].mean()
    red = _values(src, "nrp_deform_color", 4)[:, 0]
    assert red[np.argmax(d)] > red[np.argmin(d)]


def test_unmatched_vertices_are_zero_and_grey(scene):
    from nrp_addon.colors import UNMATCHED

    V, _ = icosphere(2)
    match = np.arange(len(V))
    match[V[:, 2] > 0.5] = -1
    src, _, V = _pair(lambda V: 1.1 * V, match=match)
    assert bpy.ops.nrp.deform(align="none") == {"FINISHED"}
    assert np.all(_values(src, "nrp_displacement")[match < 0] == 0)
    assert np.allclose(_values(src, "nrp_deform_color", 4)[match < 0], UNMATCHED)


def test_bad_input_changes_nothing(scene):
    src, tgt, V = _pair(lambda V: V)
    before = scene_fingerprint()
    select([tgt], active=tgt)
    with pytest.raises(RuntimeError, match="No selected mesh has a match yet"):
        bpy.ops.nrp.deform()
    src.data.attributes.new("nrp_displacement", "INT", "POINT")
    before = scene_fingerprint()
    select([src], active=src)
    with pytest.raises(RuntimeError, match="has an attribute 'nrp_displacement' of type INT/POINT"):
        bpy.ops.nrp.deform()
    assert scene_fingerprint() == before


@pytest.mark.slow
def test_headless_match_then_deformation_report(scene, tmp_path):
    """``python -m nrp_addon.headless ... --deform TOL``: match, report, save; the attributes survive the file."""
    from nrp_addon import headless

    V, F = icosphere(2)
    V = float32_exact(V)
    add_mesh("Part", V, F)
    add_mesh("Scan", float32_exact(1.1 * V), F)
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "in.blend"))
    res = headless.match_blend(tmp_path / "in.blend", ["Part"], "Scan", tmp_path / "out.blend", mode="full", deform=0.5)
    assert res["deformation"].startswith("'Part': displacement mean") and res["deformation"].endswith("passed")
    fresh_scene()
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "out.blend"))
    ob = bpy.data.objects["Part"]
    a = ob.data.attributes["nrp_displacement"]
    assert (a.data_type, a.domain, len(a.data)) == ("FLOAT", "POINT", len(V))
    assert "nrp_deform_color" in ob.data.color_attributes


def test_clear_removes_the_report(scene):
    src, _, V = _pair(lambda V: 1.1 * V)
    assert bpy.ops.nrp.deform(align="none") == {"FINISHED"}
    assert bpy.ops.nrp.clear() == {"FINISHED"}
    assert not any(a.name.startswith("nrp_") for a in src.data.attributes)
    assert "nrp_deform_summary" not in src.keys()

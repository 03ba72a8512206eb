"""Transfer Colours / UVs / Texture / Edit / Attribute in the add-on, on the real bpy module.

Scenes are small icospheres whose nrp_* match attributes are written directly (the
identity map between meshes of the same connectivity is the ground truth), so every
assertion is against an exact answer: at vertex precision the source's data arrives
unchanged; at surface precision it arrives within a small interpolation error; an edit
on a rotated copy arrives rotated; bad selections and failed writes change nothing.
"""

from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from blender_helpers import add_mesh, fail_on_second_write, float32_exact, planar_uv, scene_fingerprint, select  # noqa: E402
from conftest import icosphere  # noqa: E402

pytestmark = pytest.mark.blender


def _rot(deg=35.0):
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]]) @ np.array(
        [[1, 0, 0], [0, np.cos(a / 2), -np.sin(a / 2)], [0, np.sin(a / 2), np.cos(a / 2)]]
    )


def _matched(ob, source, match=None, part=None):
    """Write identity nrp_* attributes on ``ob`` (matched to ``source``)."""
    from nrp_addon import mesh_io

    n = len(ob.data.vertices)
    match = np.arange(n) if match is None else match
    part = np.where(match >= 0, 0, -1) if part is None else part
    mesh_io.write_results(
        ob, color=np.ones((n, 4)), match=match, confidence=np.ones(n), part=part, partner=source.name, method="test"
    )


def _scene(sub=2, targets=("T",), rotate=True):
    V, F = icosphere(sub)
    V = float32_exact(V * np.array([1.2, 1.0, 0.9]))
    src = add_mesh("S", V, F)
    obs = []
    for name in targets:
        W = float32_exact(V @ _rot().T) if rotate else V
        ob = add_mesh(name, W, F)
        _matched(ob, src)
        obs.append(ob)
    select([src] + obs, active=src)
    return src, obs, V, F


def _colors(ob, name):
    a = ob.data.color_attributes[name]
    buf = np.empty(len(a.data) * 4, np.float32)
    a.data.foreach_get("color", buf)
    return buf.reshape(-1, 4)


def _smooth_rgba(V):
    c = np.ones((len(V), 4))
    c[:, :3] = 0.5 + 0.4 * np.stack([V[:, 0], V[:, 1] * V[:, 2], np.cos(2 * V[:, 2])], 1)
    return c


def _paint(ob, V, name="Col", data_type="FLOAT_COLOR"):
    a = ob.data.color_attributes.new(name, data_type, "POINT")
    a.data.foreach_set("color", np.ascontiguousarray(_smooth_rgba(V), np.float32).ravel())
    ob.data.color_attributes.active_color = a
    return _colors(ob, name).astype(np.float64)


def _uv(ob, name):
    buf = np.empty(len(ob.data.loops) * 2, np.float32)
    ob.data.uv_layers[name].data.foreach_get("uv", buf)
    return buf.reshape(-1, 2)


# ---------------------------------------------------------------- colours
@pytest.mark.parametrize("precision", ["vertex", "surface"])
def test_colours_arrive_on_the_rotated_copy(scene, precision):
    src, (tgt,), V, F = _scene()
    want = _paint(src, V)
    assert bpy.ops.nrp.transfer_colors(precision=precision) == {"FINISHED"}
    a = tgt.data.color_attributes["Col"]
    assert (a.data_type, a.domain, len(a.data)) == ("FLOAT_COLOR", "POINT", len(V))
    assert tgt.data.color_attributes.active_color_name == "Col"
    got = _colors(tgt, "Col")
    if precision == "vertex":
        assert np.array_equal(got, want.astype(np.float32))
    else:  # smooth field, exact map: only the surface-point interpolation error remains
        err = np.abs(got - want).max(axis=1)
        assert np.median(err) < 0.02 and err.max() < 0.15


def test_byte_and_corner_colours_are_read_and_the_type_kept(scene):
    src, (tgt,), V, F = _scene(rotate=False)
    a = src.data.color_attributes.new("Paint", "BYTE_COLOR", "CORNER")
    cv = np.empty(len(src.data.loops), np.int32)
    src.data.loops.foreach_get("vertex_index", cv)
    a.data.foreach_set("color", np.ascontiguousarray(_smooth_rgba(V)[cv], np.float32).ravel())
    assert bpy.ops.nrp.transfer_colors(color_name="Paint", precision="vertex") == {"FINISHED"}
    b = tgt.data.color_attributes["Paint"]
    assert (b.data_type, b.domain) == ("BYTE_COLOR", "POINT")
    assert np.abs(_colors(tgt, "Paint") - _smooth_rgba(V)).max() < 0.02  # 8-bit storage


def test_all_matches_reaches_every_part_and_every_matched_mesh(scene):
    """One call after Find Parts: a target holding two parts, and another mesh not even selected."""
    V, F = icosphere(2)
    V = float32_exact(V)
    src = add_mesh("Query", V, F)
    two = add_mesh(
        "TwoParts", np.concatenate([V - [2, 0, 0], V @ _rot().T + [2, 0, 0]]), np.concatenate([F, F + len(V)])
    )
    _matched(two, src, match=np.concatenate([np.arange(len(V))] * 2), part=np.repeat([0, 1], len(V)))
    other = add_mesh("Other", V * 0.5, F)
    _matched(other, src)
    add_mesh("Unrelated", V, F)
    want = _paint(src, V)
    select([src], active=src)
    assert bpy.ops.nrp.transfer_colors(all_matches=True, precision="vertex") == {"FINISHED"}
    assert np.array_equal(_colors(two, "Col"), np.concatenate([want, want]).astype(np.float32))
    assert np.array_equal(_colors(other, "Col"), want.astype(np.float32))
    assert "Col" not in bpy.data.objects["Unrelated"].data.color_attributes
    # surface precision, per part: both parts get the smooth field (parts are not mixed)
    assert bpy.ops.nrp.transfer_colors(all_matches=True, precision="surface") == {"FINISHED"}
    err = np.abs(_colors(two, "Col") - np.concatenate([want, want])).max(axis=1)
    assert np.median(err[: len(V)]) < 0.02 and np.median(err[len(V) :]) < 0.02


def test_unmatched_vertices_keep_their_colour(scene):
    src, (tgt,), V, F = _scene()
    want = _paint(src, V)
    keep = tgt.data.color_attributes.new("Col", "FLOAT_COLOR", "POINT")
    keep.data.foreach_set("color", np.full(len(V) * 4, 0.25, np.float32))
    match = np.arange(len(V))
    match[::3] = -1
    _matched(tgt, src, match=match)
    assert bpy.ops.nrp.transfer_colors(precision="vertex") == {"FINISHED"}
    got = _colors(tgt, "Col")
    assert np.all(got[match < 0] == 0.25)
    assert np.array_equal(got[match >= 0], want[match >= 0].astype(np.float32))


# ------------------------------------------------------------------- attribute
def test_attribute_float_is_interpolated_and_int_is_copied(scene):
    src, (tgt,), V, F = _scene()
    w = src.data.attributes.new("weight", "FLOAT", "POINT")
    wv = (V[:, 0] + V[:, 1] ** 2).astype(np.float32)
    w.data.foreach_set("value", wv)
    ids = src.data.attributes.new("ids", "INT", "POINT")
    ids.data.foreach_set("value", np.arange(len(V), dtype=np.int32))
    assert bpy.ops.nrp.transfer(attribute="weight") == {"FINISHED"}
    assert bpy.ops.nrp.transfer(attribute="ids") == {"FINISHED"}
    got = np.empty(len(V), np.float32)
    tgt.data.attributes["weight"].data.foreach_get("value", got)
    assert np.median(np.abs(got - wv)) < 0.02
    gi = np.empty(len(V), np.int32)
    tgt.data.attributes["ids"].data.foreach_get("value", gi)
    assert np.array_equal(gi, np.arange(len(V)))  # integers never interpolated


# ------------------------------------------------------------------------ UVs
@pytest.mark.parametrize("precision", ["vertex", "surface"])
def test_uvs_arrive_per_loop(scene, precision):
    src, (tgt,), V, F = _scene()
    uv = planar_uv(src)
    assert bpy.ops.nrp.transfer_uvs(precision=precision) == {"FINISHED"}
    assert tgt.data.uv_layers.active.name == "UVMap"
    got = _uv(tgt, "UVMap")
    assert got.shape == uv.shape
    err = np.abs(got - uv).max(axis=1)
    if precision == "vertex":
        assert err.max() < 1e-6
    else:
        assert np.median(err) < 0.01


def test_texture_is_baked_into_the_targets_own_uvs(scene):
    src, (tgt,), V, F = _scene()
    planar_uv(src)
    tuv = planar_uv(tgt)  # the target's own layout (of its rotated shape)
    h = w = 64
    yy, xx = np.mgrid[0:h, 0:w]
    img = np.ones((h, w, 4), np.float32)
    img[..., 0], img[..., 1] = (xx + 0.5) / w, (yy + 0.5) / h  # red = u, green = v (rows bottom-up in Blender)
    im = bpy.data.images.new("Grad", w, h, float_buffer=True)
    im.pixels.foreach_set(img.ravel())
    assert bpy.ops.nrp.transfer_texture(image_name="Grad", precision="vertex") == {"FINISHED"}
    out = bpy.data.images[tgt["nrp_texture"]]
    assert tuple(out.size) == (w, h)
    px = np.empty(w * h * 4, np.float32)
    out.pixels.foreach_get(px)
    px = px.reshape(h, w, 4)
    cov = px[..., 3] > 0
    assert cov.mean() > 0.2
    # each covered texel of the target shows the source texel of the same surface point:
    # the source's (u, v) there, which the red/green channels encode
    from nrp_core.mesh import make_shape
    from nrp_core.transfer.texture import rasterize_uv

    cv = np.empty(len(tgt.data.loops), np.int32)
    tgt.data.loops.foreach_get("vertex_index", cv)
    shape = make_shape(V, (cv.astype(np.int64), np.full(len(F), 3)))
    pix, tri, bary = rasterize_uv(tuv[shape.face_corners], (h, w))
    suv = np.einsum("pj,pjd->pd", bary, _uv(src, "UVMap")[shape.face_corners][tri])
    got = px[::-1][pix[:, 0], pix[:, 1], :2]  # top-first rows, as rasterize_uv counts them
    assert np.median(np.abs(got - suv)) < 0.02


# ----------------------------------------------------------------------- edit
def test_edit_becomes_a_rotated_shape_key_on_each_target(scene):
    src, (t1, t2), V, F = _scene(targets=("T1", "T2"))
    src.shape_key_add(name="Basis", from_mix=False)
    kb = src.shape_key_add(name="Bump", from_mix=False)
    n = V / np.linalg.norm(V, axis=1, keepdims=True)
    bump = 0.2 * np.exp(-np.sum((V - V[0]) ** 2, 1) / 0.1)[:, None] * n
    kb.data.foreach_set("co", (V + bump).astype(np.float32).ravel())
    src.active_shape_key_index = 1
    t2.shape_key_add(name="Basis", from_mix=False)  # one target already has keys
    assert bpy.ops.nrp.transfer_edit(precision="vertex") == {"FINISHED"}
    R = _rot()
    for t in (t1, t2):
        blocks = t.data.shape_keys.key_blocks
        assert [b.name for b in blocks] == ["Basis", "Bump"]
        co = np.empty(len(V) * 3, np.float32)
        blocks["Bump"].data.foreach_get("co", co)
        base = np.empty(len(V) * 3, np.float32)
        blocks["Basis"].data.foreach_get("co", base)
        moved = (co - base).reshape(-1, 3)
        assert np.abs(moved - bump @ R.T).max() < 2e-3 * 0.2
    # as a displacement attribute instead
    assert bpy.ops.nrp.transfer_edit(precision="vertex", output="ATTRIBUTE") == {"FINISHED"}
    a = t1.data.attributes["nrp_edit"]
    assert (a.data_type, a.domain) == ("FLOAT_VECTOR", "POINT")


# --------------------------------------------------------------------- errors
def test_bad_selections_are_refused_and_change_nothing(scene):
    src, (tgt,), V, F = _scene()
    before = scene_fingerprint()
    select([src], active=src)
    with pytest.raises(RuntimeError, match="Only the source 'S' is selected"):
        bpy.ops.nrp.transfer_colors()  # and no colour attribute either
    select([src, tgt], active=src)
    with pytest.raises(RuntimeError, match="has no colour attribute"):
        bpy.ops.nrp.transfer_colors()
    with pytest.raises(RuntimeError, match="has no UV map"):
        bpy.ops.nrp.transfer_uvs()
    with pytest.raises(RuntimeError, match="no shape key"):
        bpy.ops.nrp.transfer_edit()
    with pytest.raises(RuntimeError, match="has no UV map"):
        bpy.ops.nrp.transfer_texture()
    stranger = add_mesh("X", V, F)
    _matched(stranger, tgt)
    select([src, stranger], active=src)
    with pytest.raises(RuntimeError, match="was matched to 'T', not to the active 'S'"):
        bpy.ops.nrp.transfer_colors()
    after = scene_fingerprint()
    del after["X"]
    assert after == before
    planar_uv(src)
    select([src, tgt], active=src)
    with pytest.raises(RuntimeError, match="No image to transfer from 'S'"):
        bpy.ops.nrp.transfer_texture()
    bpy.data.images.new("Img", 8, 8)
    with pytest.raises(RuntimeError, match="'T' has no UV map of its own"):
        bpy.ops.nrp.transfer_texture(image_name="Img")
    assert scene_fingerprint()["T"] == before["T"]


def test_failed_write_on_the_second_target_puts_the_first_back(scene, monkeypatch):
    from nrp_addon.tasks.fields import ColorsTask

    src, (t1, t2), V, F = _scene(targets=("T1", "T2"))
    _paint(src, V)
    before = scene_fingerprint()
    calls = fail_on_second_write(monkeypatch, ColorsTask)
    with pytest.raises(RuntimeError, match="disk full"):
        bpy.ops.nrp.transfer_colors(precision="vertex")
    assert calls == ["T1", "T2"] and scene_fingerprint() == before


def test_cancel_before_writing_changes_nothing(scene):
    from nrp_addon.tasks.fields import ColorsTask
    from nrp_core.errors import NRPCancelled

    src, (tgt,), V, F = _scene()
    _paint(src, V)
    before = scene_fingerprint()
    task = ColorsTask(precision="surface")
    data = task.read(bpy.context)

    def cancel(f, m):
        raise NRPCancelled("Esc")

    with pytest.raises(NRPCancelled):
        task.compute(data, cancel)
    assert scene_fingerprint() == before


def test_failed_edit_write_removes_the_keys_it_added(scene, monkeypatch):
    from nrp_addon.tasks.shape_keys import EditTask

    src, (t1, t2), V, F = _scene(targets=("T1", "T2"))
    src.shape_key_add(name="Basis", from_mix=False)
    kb = src.shape_key_add(name="Edit", from_mix=False)
    kb.data.foreach_set("co", (V * 1.05).astype(np.float32).ravel())
    src.active_shape_key_index = 1
    t2.shape_key_add(name="Basis", from_mix=False)
    t2.shape_key_add(name="Edit", from_mix=False)  # already there: its old values must come back
    old = np.empty(len(V) * 3, np.float32)
    t2.data.shape_keys.key_blocks["Edit"].data.foreach_get("co", old)
    real = EditTask.write
    state = {"n": 0}

    def flaky(self, ob, *args):
        undo = real(self, ob, *args)
        state["n"] += 1
        if state["n"] == 2:
            undo()  # its own part written, then the failure: both must be put back
            raise RuntimeError("no more memory")
        return undo

    monkeypatch.setattr(EditTask, "write", flaky)
    with pytest.raises(RuntimeError, match="no more memory"):
        bpy.ops.nrp.transfer_edit(precision="vertex")
    assert t1.data.shape_keys is None
    now = np.empty(len(V) * 3, np.float32)
    t2.data.shape_keys.key_blocks["Edit"].data.foreach_get("co", now)
    assert [b.name for b in t2.data.shape_keys.key_blocks] == ["Basis", "Edit"] and np.array_equal(now, old)

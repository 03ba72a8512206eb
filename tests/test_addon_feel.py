"""The add-on behaving as Blender users expect (issue #21), on the real bpy module.

The result shows at once (the 3D Viewport's shading, or the NRP material in Material
Preview); the reference is grey where it has no partner; vertex groups transfer like
Data Transfer's, through the map; Transfer buttons are greyed out with the reason; a
texture transfer is wired into the target's material; failures change nothing.
"""

from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from blender_helpers import add_mesh, fail_on_second_write, float32_exact, planar_uv, scene_fingerprint, select  # noqa: E402
from conftest import icosphere  # noqa: E402

pytestmark = pytest.mark.blender


def _spaces():
    from nrp_addon import viewport

    return viewport.view3d_spaces(bpy.context)


def _attr(ob, name, width=1, key="value", dtype=np.float32):
    a = ob.data.attributes[name]
    buf = np.empty(len(a.data) * width, dtype)
    a.data.foreach_get(key, buf)
    return buf.reshape(-1, width) if width > 1 else buf


def _pair(sub=2):
    V, F = icosphere(sub)
    S = V * np.array([1.35, 1.0, 0.8])
    S[:, 2] += 0.25 * S[:, 0] ** 2
    return float32_exact(V), float32_exact(S), F


def _rot(deg=35.0):
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])


def _matched(ob, source, match=None):
    from nrp_addon import mesh_io

    n = len(ob.data.vertices)
    match = np.arange(n) if match is None else match
    mesh_io.write_results(
        ob,
        color=np.ones((n, 4)),
        match=match,
        confidence=np.ones(n),
        part=np.where(match >= 0, 0, -1),
        partner=source.name,
        method="test",
    )


def _identity_scene(targets=("T",)):
    """A source and moved (rotated, shifted) copies of it, matched vertex to vertex."""
    V, F = icosphere(2)
    V = float32_exact(V * np.array([1.2, 1.0, 0.9]))
    src = add_mesh("S", V, F)
    obs = []
    for k, name in enumerate(targets):
        ob = add_mesh(name, float32_exact(V @ _rot(35 + 20 * k).T + [3.0 + 3 * k, 0.5, 0]), F)
        _matched(ob, src)
        obs.append(ob)
    select([src] + obs, active=src)
    return src, obs, V, F


def _groups(ob):
    """{group name: {vertex: weight}} of ``ob``."""
    out = {g.name: {} for g in ob.vertex_groups}
    names = {g.index: g.name for g in ob.vertex_groups}
    for v in ob.data.vertices:
        for g in v.groups:
            out[names[g.group]][v.index] = g.weight
    return out


def _skin(src, V):
    """Two smooth weight groups (weights > 0 where assigned) and an empty one."""
    leg = src.vertex_groups.new(name="Leg_L")
    w = np.clip(2.5 * (V[:, 0] - 0.1), 0, 1)
    for i in np.flatnonzero(w > 0):
        leg.add([int(i)], float(w[i]), "REPLACE")
    spine = src.vertex_groups.new(name="Spine")
    s = np.exp(-4 * V[:, 2] ** 2)
    for i in np.flatnonzero(s > 0.2):
        spine.add([int(i)], float(s[i]), "REPLACE")
    src.vertex_groups.new(name="Empty")
    return _groups(src)


# ------------------------------------------------------------ the result at once
@pytest.mark.slow
def test_match_shows_nrp_color_in_the_viewport_without_another_click(scene):
    Vr, Vs, F = _pair()
    src = add_mesh("Source", Vs, F)
    ref = add_mesh("Reference", Vr, F, active=True)
    spaces = _spaces()
    assert spaces, "the bpy module's startup screen has a 3D Viewport"
    for s in spaces:
        s.shading.type, s.shading.color_type = "SOLID", "MATERIAL"
    assert bpy.ops.nrp.match(mode="full") == {"FINISHED"}
    assert all(s.shading.type == "SOLID" and s.shading.color_type == "VERTEX" for s in spaces)
    for ob in (src, ref):
        assert ob.data.color_attributes.active_color_name == "nrp_color"
        assert len(ob.material_slots) == 0  # Solid view needs no material


@pytest.mark.slow
def test_material_preview_gets_the_nrp_material(scene):
    from nrp_addon import viewport

    Vr, Vs, F = _pair()
    src = add_mesh("Source", Vs, F)
    own = bpy.data.materials.new("Own")
    src.data.materials.append(own)
    ref = add_mesh("Reference", Vr, F, active=True)
    for s in _spaces():
        s.shading.type = "MATERIAL"
    assert bpy.ops.nrp.match(mode="full") == {"FINISHED"}
    for ob in (src, ref):
        assert ob.material_slots[0].material.name == viewport.MATERIAL_NAME
    assert src.material_slots[0].link == "OBJECT" and src.data.materials[0] == own  # the mesh's own kept
    assert all(s.shading.type == "MATERIAL" for s in _spaces())  # the user's shading mode stays


def test_show_result_without_a_viewport_only_sets_the_active_colour(scene):
    from nrp_addon import viewport

    V, F = icosphere(1)
    ob = add_mesh("A", V, F, active=True)
    _matched(ob, ob)
    ob.data.color_attributes.new("Paint", "FLOAT_COLOR", "POINT")
    ob.data.color_attributes.active_color = ob.data.color_attributes["Paint"]

    class Headless:  # what a context without windows offers
        window_manager = type("WM", (), {"windows": []})()
        screen = None

    assert viewport.show_result(Headless(), [ob]) == "none"
    assert ob.data.color_attributes.active_color_name == "nrp_color" and len(ob.material_slots) == 0
    # the View3D spaces of the file's screens take the same shading when asked
    spaces = [
        s for scr in bpy.data.screens for a in scr.areas if a.type == "VIEW_3D" for s in a.spaces if s.type == "VIEW_3D"
    ]
    assert spaces
    viewport.show_attribute_shading(spaces)
    assert all(viewport.shows_attributes(s) for s in spaces)


def test_reference_is_grey_where_it_has_no_partner(scene):
    """A source covering half the reference: the other half of the reference is grey and
    -1; the covered half keeps the palette, which the source's vertices share."""
    from nrp_addon.colors import UNMATCHED, region_colors
    from nrp_addon.tasks.match import MatchTask
    from nrp_core.maps import Map

    Vr, Vs, F = _pair()
    src = add_mesh("Source", Vs, F)
    ref = add_mesh("Reference", Vr, F, active=True)
    task = MatchTask(mode="full")
    data = task.read(bpy.context)
    n = len(Vr)
    target = np.where(Vr[:, 0] > 0, np.arange(n), -1)  # source i -> reference i on one side only
    m = Map(target=target, confidence=np.where(target >= 0, 0.9, 0).astype(np.float32), meta={"mode": "full"})
    task.apply(bpy.context, data, {"maps": {"Source": m}, "seconds": 0.1})
    inv = _attr(ref, "nrp_match", dtype=np.int32)
    rc, sc = _attr(ref, "nrp_color", 4, "color"), _attr(src, "nrp_color", 4, "color")
    assert (inv < 0).sum() == (Vr[:, 0] <= 0).sum()
    assert np.all(rc[inv < 0] == UNMATCHED)
    palette = region_colors(Vr, F)
    assert np.array_equal(rc[inv >= 0], palette[inv >= 0])
    assert np.array_equal(sc[target >= 0], palette[target[target >= 0]]) and np.all(sc[target < 0] == UNMATCHED)


# ------------------------------------------------------------- vertex groups
def test_vertex_groups_arrive_exactly_on_a_moved_copy(scene):
    src, (tgt,), V, F = _identity_scene()
    want = _skin(src, V)
    assert bpy.ops.nrp.transfer_vertex_groups(precision="vertex") == {"FINISHED"}
    got = _groups(tgt)
    assert list(got) == ["Leg_L", "Spine", "Empty"]  # every group, by name, in order
    for name, weights in want.items():  # same members (weight > 0 only, as Data Transfer), same weights
        assert got[name] == weights, name
    assert got["Empty"] == {}


def test_vertex_groups_at_surface_precision_and_one_group_by_name(scene):
    src, (tgt,), V, F = _identity_scene()
    want = _skin(src, V)
    assert bpy.ops.nrp.transfer_vertex_groups(group="Spine") == {"FINISHED"}  # surface precision
    got = _groups(tgt)
    assert list(got) == ["Spine"]
    ids = sorted(set(got["Spine"]) | set(want["Spine"]))
    g = np.array([got["Spine"].get(i, 0.0) for i in ids])
    w = np.array([want["Spine"].get(i, 0.0) for i in ids])
    assert np.abs(g - w).max() < 1e-4


def test_transfer_attribute_takes_a_vertex_group_name(scene):
    src, (tgt,), V, F = _identity_scene()
    want = _skin(src, V)
    assert bpy.ops.nrp.transfer(attribute="Leg_L", precision="vertex") == {"FINISHED"}
    assert _groups(tgt) == {"Leg_L": want["Leg_L"]}
    with pytest.raises(RuntimeError, match="has no attribute or vertex group 'Arm'"):
        bpy.ops.nrp.transfer(attribute="Arm")


def test_existing_target_weights_are_replaced_like_data_transfer(scene):
    """A vertex already in the group takes the transferred weight, 0 included (as Data
    Transfer writes it); unmatched vertices keep theirs."""
    src, (tgt,), V, F = _identity_scene()
    want = _skin(src, V)
    match = np.arange(len(V))
    match[V[:, 1] > 0.6] = -1  # a cap without partners
    _matched(tgt, src, match)
    old = tgt.vertex_groups.new(name="Leg_L")
    old.add([int(i) for i in range(len(V))], 0.5, "REPLACE")
    assert bpy.ops.nrp.transfer_vertex_groups(precision="vertex") == {"FINISHED"}
    got = _groups(tgt)["Leg_L"]
    assert len(got) == len(V)  # every vertex was a member and stays one
    for i in range(len(V)):
        expect = 0.5 if match[i] < 0 else want["Leg_L"].get(i, 0.0)
        assert got[i] == pytest.approx(expect, abs=1e-7), i


def test_failed_vertex_group_write_changes_nothing(scene, monkeypatch):
    from nrp_addon.tasks.vertex_groups import VertexGroupsTask

    src, (t1, t2), V, F = _identity_scene(targets=("T1", "T2"))
    _skin(src, V)
    keep = t1.vertex_groups.new(name="Spine")
    keep.add([0, 1, 2], 0.25, "REPLACE")
    before, groups = scene_fingerprint(), {o.name: _groups(o) for o in (t1, t2)}
    calls = fail_on_second_write(monkeypatch, VertexGroupsTask)
    with pytest.raises(RuntimeError, match="disk full"):
        bpy.ops.nrp.transfer_vertex_groups(precision="vertex")
    assert calls == ["T1", "T2"]
    assert scene_fingerprint() == before and {o.name: _groups(o) for o in (t1, t2)} == groups


# ------------------------------------------------------------- greyed buttons
TRANSFERS = ("transfer_colors", "transfer_uvs", "transfer_texture", "transfer_edit", "transfer_vertex_groups")


def _refused(idname: str, match: str) -> None:
    op = getattr(bpy.ops.nrp, idname)
    assert not op.poll(), idname
    cls = getattr(bpy.types, f"NRP_OT_{idname}")
    assert match in cls.task_class.poll_problem(bpy.context)  # the same text as the poll message ...
    before = scene_fingerprint()
    with pytest.raises(RuntimeError, match=match):  # ... which a script gets as its error
        op()
    assert scene_fingerprint() == before


def test_transfer_buttons_are_greyed_out_without_a_map(scene):
    V, F = icosphere(1)
    src = add_mesh("S", V, F)
    tgt = add_mesh("T", V, F)
    select([src, tgt], active=src)
    for idname in TRANSFERS + ("transfer",):
        _refused(idname, "'T' has no match yet")


def test_transfer_buttons_are_greyed_out_without_their_input(scene):
    src, (tgt,), V, F = _identity_scene()
    _refused("transfer_colors", "'S' has no colour attribute")
    _refused("transfer_uvs", "'S' has no UV map")
    _refused("transfer_texture", "'S' has no UV map")
    _refused("transfer_edit", "'S' has no shape key")
    _refused("transfer_vertex_groups", "'S' has no vertex groups")
    assert bpy.ops.nrp.transfer.poll()  # the attribute is a property: the run decides
    src.data.uv_layers.new(name="UVMap")
    _refused("transfer_texture", "No image to transfer from 'S'")
    # with the inputs there the buttons are live
    src.data.color_attributes.new("Col", "FLOAT_COLOR", "POINT")
    src.shape_key_add(name="Basis", from_mix=False)
    src.shape_key_add(name="Edit", from_mix=False)
    src.vertex_groups.new(name="G")
    bpy.data.images.new("Img", 4, 4)
    for idname in TRANSFERS:
        assert getattr(bpy.ops.nrp, idname).poll(), idname


def test_all_matches_from_a_script_is_not_blocked_by_the_poll(scene):
    """Only the source selected: the panel's All Matches is off, but a script passing
    all_matches=True must still run (the poll cannot see the operator's properties)."""
    src, (tgt,), V, F = _identity_scene()
    want = _skin(src, V)
    select([src], active=src)
    assert not scene.nrp.transfer_all_matches
    assert bpy.ops.nrp.transfer_vertex_groups.poll()
    assert bpy.ops.nrp.transfer_vertex_groups(all_matches=True, precision="vertex") == {"FINISHED"}
    assert _groups(tgt)["Leg_L"] == want["Leg_L"]
    with pytest.raises(RuntimeError, match="Only the source 'S' is selected"):
        bpy.ops.nrp.transfer_vertex_groups()


# ------------------------------------------------------------ texture material
def _uv_and_image(src, tgt):
    for ob in (src, tgt):
        planar_uv(ob)
    im = bpy.data.images.new("Grad", 32, 32, float_buffer=True)
    px = np.ones((32, 32, 4), np.float32)
    px[..., 0] = np.linspace(0, 1, 32)[None]
    im.pixels.foreach_set(px.ravel())
    mat = bpy.data.materials.new("Skin")
    tex = mat.node_tree.nodes.new("ShaderNodeTexImage")
    tex.image = im
    src.data.materials.append(mat)
    return im


def _base_color_image(ob):
    mat = ob.material_slots[0].material
    bsdf = next(n for n in mat.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
    link = bsdf.inputs["Base Color"].links[0]
    node = link.from_node
    assert node.type == "TEX_IMAGE"
    uv = node.inputs["Vector"].links[0].from_node
    return mat, node.image, uv.uv_map


def test_texture_transfer_wires_the_baked_image_into_the_target_material(scene):
    src, (tgt,), V, F = _identity_scene()
    _uv_and_image(src, tgt)
    own = bpy.data.materials.new("TargetOwn")
    tgt.data.materials.append(own)
    assert bpy.ops.nrp.transfer_texture(precision="vertex") == {"FINISHED"}
    mat, image, uv_map = _base_color_image(tgt)
    assert image == bpy.data.images[tgt["nrp_texture"]] and uv_map == "UVMap"
    assert tgt.material_slots[0].link == "OBJECT" and tgt.data.materials[0] == own  # the mesh's own kept
    # a second transfer updates that material instead of making another
    n_mats = len(bpy.data.materials)
    assert bpy.ops.nrp.transfer_texture(precision="vertex") == {"FINISHED"}
    mat2, image2, _ = _base_color_image(tgt)
    assert mat2 == mat and image2 == bpy.data.images[tgt["nrp_texture"]] and image2 != image
    assert len(bpy.data.materials) == n_mats


def test_texture_transfer_onto_a_mesh_without_material(scene):
    src, (tgt,), V, F = _identity_scene()
    _uv_and_image(src, tgt)
    assert bpy.ops.nrp.transfer_texture(precision="vertex") == {"FINISHED"}
    mat, image, _ = _base_color_image(tgt)
    assert tgt.data.materials[0] == mat and image.name == tgt["nrp_texture"]


def test_failed_texture_wiring_changes_nothing(scene, monkeypatch):
    from nrp_addon.tasks import texture

    src, (t1, t2), V, F = _identity_scene(targets=("T1", "T2"))
    _uv_and_image(src, t1)
    me2 = t2.data  # t2 needs its own UVs too
    me2.uv_layers.new(name="UVMap")
    before = scene_fingerprint()
    mats, imgs = sorted(bpy.data.materials.keys()), sorted(bpy.data.images.keys())
    slots = {o.name: [(s.link, s.material) for s in o.material_slots] for o in (t1, t2)}
    real = texture.wire_texture
    calls = []

    def failing(ob, image, uv_name):
        calls.append(ob.name)
        if len(calls) == 2:
            raise RuntimeError("no more memory")
        return real(ob, image, uv_name)

    monkeypatch.setattr(texture, "wire_texture", failing)
    with pytest.raises(RuntimeError, match="no more memory"):
        bpy.ops.nrp.transfer_texture(precision="vertex")
    assert calls == ["T1", "T2"]
    assert scene_fingerprint() == before
    assert sorted(bpy.data.materials.keys()) == mats and sorted(bpy.data.images.keys()) == imgs
    assert {o.name: [(s.link, s.material) for s in o.material_slots] for o in (t1, t2)} == slots


def test_material_button_off_leaves_no_empty_slot(scene):
    V, F = icosphere(1)
    ob = add_mesh("A", V, F, active=True)
    _matched(ob, ob)
    bpy.ops.nrp.color_material()
    assert len(ob.material_slots) == 1
    bpy.ops.nrp.color_material()
    assert len(ob.material_slots) == 0


def test_the_status_line_estimate_reads_the_real_tasks(scene):
    """What invoke puts on the status line before the job starts (a UI-only path)."""
    from nrp_addon import estimate
    from nrp_addon.tasks.match import MatchTask
    from nrp_addon.tasks.vertex_groups import VertexGroupsTask

    Vr, Vs, F = _pair()
    add_mesh("Source", Vs, F)
    add_mesh("Reference", Vr, F, active=True)
    task = MatchTask(mode="full")
    counts = task.vertex_counts(task.read(bpy.context))
    assert estimate.status_phrase(task.method, counts) == "starting"  # 162 vertices: below 20k, nothing to say
    text = estimate.status_phrase(task.method, counts, threshold=100)
    assert text.startswith("about ") and text.endswith(f"for 2 meshes of {len(Vr) / 1000:.1f}k vertices")
    src, _, V, _ = _identity_scene()
    _skin(src, V)
    vg = VertexGroupsTask()
    assert (
        estimate.status_phrase(vg.method, vg.vertex_counts(vg.read(bpy.context)), threshold=0) == "starting"
    )  # not estimated

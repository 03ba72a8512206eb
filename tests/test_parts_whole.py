"""Whole parts (nrp_core.parts.completion), one sample density (nrp_core.parts.resolution)
and decimated proxies (nrp_core.mesh.decimate)."""

from pathlib import Path

import igl
import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from nrp_core.errors import NRPInputError
from nrp_core.mesh import load_shape, make_shape
from nrp_core.mesh.components import subshape
from nrp_core.mesh.decimate import decimated, mean_spacing
from nrp_core.parts import find_parts
from nrp_core.parts.completion import border_band, complete_part
from nrp_core.parts.resolution import plan_proxies

CREATURE = Path(__file__).resolve().parents[1] / "sample_scenes" / "data" / "creature"


@pytest.fixture(scope="module")
def pose1():
    path = CREATURE / "Creature_pose1.ply"
    if not path.is_file():
        pytest.skip("sample scenes not generated")
    return load_shape(path)


def _top_of(shape, radius=0.45):
    """``keep (n,) bool``: the vertices within ``radius`` (Euclidean) of the highest vertex (the head) that
    are connected to it through faces among them (one piece, no loose vertex)."""
    tip = int(np.argmax(shape.vertices[:, 2]))
    ball = np.linalg.norm(shape.vertices - shape.vertices[tip], axis=1) <= radius
    f = shape.faces[ball[shape.faces].all(axis=1)]
    g = sp.coo_matrix((np.ones(f.size), (f.ravel(), np.roll(f, 1, axis=1).ravel())), shape=(shape.n_vertices,) * 2)
    _, comp = connected_components(g, directed=False)
    return ball & (comp == comp[tip])


def _rigid(shape, seed):
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    return make_shape(shape.vertices @ q.T + rng.normal(size=3), shape.faces, name=f"{shape.name}_moved")


def test_decimated_keeps_area_and_components_and_returns_small_meshes_as_they_are(pose1):
    d = decimated(pose1, 800)
    assert abs(d.n_vertices - 800) <= 40
    assert abs(d.area / pose1.area - 1) < 0.05
    assert d.n_components == pose1.n_components
    assert mean_spacing(d) > 1.5 * mean_spacing(pose1)
    assert decimated(pose1, pose1.n_vertices) is pose1
    with pytest.raises(NRPInputError, match="at least 4"):
        decimated(pose1, 3)


def test_a_large_reduction_stays_on_the_surface_and_ignores_placement_and_units(pose1, monkeypatch):
    """2436 -> 200 vertices with the shortest-edge stage before qslim (PRE_COLLAPSE_FACTOR; the
    size floor lowered so that this small mesh takes it): every original vertex lies within a
    coarse spacing of the result, and a rotated, moved, x1000 copy decimates to the same
    vertices moved alike."""
    import nrp_core.mesh.decimate as decimate

    monkeypatch.setattr(decimate, "PRE_COLLAPSE_ABOVE_FACES", 0)
    assert pose1.n_faces > decimate.PRE_COLLAPSE_FACTOR * 2 * 200
    d = decimated(pose1, 200)
    assert abs(d.n_vertices - 200) <= 20 and d.n_components == pose1.n_components
    dist = np.sqrt(igl.point_mesh_squared_distance(pose1.vertices, d.vertices, d.faces)[0])
    assert dist.max() < mean_spacing(d)
    rng = np.random.default_rng(3)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    shift = rng.normal(size=3) * 50
    moved = make_shape(1000.0 * pose1.vertices @ q.T + shift, pose1.faces, name="moved")
    dm = decimated(moved, 200)
    assert dm.n_vertices == d.n_vertices
    back = (dm.vertices - shift) @ q / 1000.0
    gap = cKDTree(d.vertices).query(back)[0]
    assert gap.max() < 1e-6 * np.sqrt(pose1.area)


def test_border_band_is_the_open_border_and_its_ring(pose1):
    leg = subshape(pose1, _top_of(pose1), name="leg")
    b0, b1 = border_band(leg, 0), border_band(leg, 1)
    assert b0.any() and np.all(b1[b0]) and b1.sum() > b0.sum()
    assert not border_band(pose1, 1).any()  # a closed mesh has no border


def test_complete_part_recovers_a_crop_from_a_few_correct_matches_under_rigid_motion(pose1):
    """The query is a crop of the target (moved rigidly): from 12 correct matches the whole
    crop is mapped to itself and the region is the crop."""
    keep = _top_of(pose1)
    leg = subshape(pose1, keep, name="leg")
    truth = np.flatnonzero(keep)  # target vertex of each query internal vertex
    target = _rigid(pose1, 3)
    f = np.full(leg.n_vertices, -1, dtype=np.int64)
    some = np.random.default_rng(0).choice(leg.n_vertices, 12, replace=False)
    f[some] = truth[some]
    whole = complete_part(leg, target, f)
    assert whole is not None and whole.filled == leg.n_vertices - 12
    err = np.linalg.norm(target.vertices[whole.f] - target.vertices[truth], axis=1)
    edge = float(np.mean(np.linalg.norm(np.diff(pose1.vertices[pose1.edges], axis=1)[:, 0], axis=1)))
    assert np.mean(err <= 1.5 * edge) >= 0.95
    region = np.zeros(target.n_vertices, bool)
    region[whole.region] = True
    assert region[keep].mean() >= 0.95  # coverage
    assert (~keep[region]).mean() <= 0.1  # leakage
    assert np.all(whole.inverse[~region] == -1) and whole.inverse[region].max() < leg.n_vertices
    assert complete_part(leg, target, np.full(leg.n_vertices, -1)) is None


def test_find_parts_labels_the_whole_part_and_the_map_file_carries_the_labels(pose1):
    keep = _top_of(pose1)
    leg = subshape(pose1, keep, name="leg")
    leg = make_shape(leg.vertices, leg.faces, name="leg")  # its own numbering
    res = find_parts(leg, pose1, 1)
    labels, inverse = res.mesh_labels(0)
    assert labels.shape == inverse.shape == (pose1.n_original,)
    region = labels == 0
    assert region[keep].mean() >= 0.9 and (~keep[region]).mean() <= 0.1
    assert np.array_equal(region, inverse >= 0) and inverse.max() < leg.n_vertices
    arrays = res.to_arrays()
    assert np.array_equal(arrays["labels"], res.labels) and arrays["target_offsets"].tolist() == [0, pose1.n_original]
    grown = find_parts(leg, pose1, 1, whole_parts=False)
    assert (grown.labels == 0).sum() <= (grown.maps[0] >= 0).sum()  # without: the grown map's image only


def test_plan_proxies_leaves_meshes_below_the_caps_alone_and_brings_finer_ones_to_one_spacing(pose1):
    leg = subshape(pose1, _top_of(pose1), name="leg")
    plan = plan_proxies(leg, [pose1], query_vertices=5000, scene_vertices=100000)
    assert not plan.proxied and plan.query is leg and plan.targets[0] is pose1
    plan = plan_proxies(leg, [pose1, pose1], query_vertices=leg.n_vertices // 3, scene_vertices=100000)
    assert plan.proxied and plan.query.n_vertices < 0.45 * leg.n_vertices
    for t in plan.targets:
        assert abs(mean_spacing(t) / mean_spacing(plan.query) - 1) < 0.2  # one spacing
    assert "proxies" in plan.note(leg, [pose1, pose1])
    assert not plan_proxies(leg, [pose1], query_vertices=10, scene_vertices=10, mode="full").proxied


def test_find_parts_on_a_finer_remeshing_matches_through_proxies(pose1):
    """The target Loop-subdivided (4x the vertices, every vertex moved): forced through proxies at the original density,
    the part found on the fine mesh is the leg, labelled at every fine vertex."""
    keep = _top_of(pose1)
    leg = make_shape(*(lambda s: (s.vertices, s.faces))(subshape(pose1, keep)), name="leg")
    v, f = igl.loop(pose1.vertices, pose1.faces.astype(np.int64))  # moves every vertex: a new meshing
    fine = make_shape(v, f, name="fine")
    res = find_parts(leg, fine, 1, proxy_query_vertices=leg.n_vertices, resolution="proxy")
    assert "proxies" in res.info["resolution"]
    assert res.maps.shape == (1, leg.n_original) and (res.maps[0] >= 0).all()
    on_leg = keep[cKDTree(pose1.vertices).query(fine.vertices)[1]]  # fine vertices of the leg
    labels, _ = res.mesh_labels(0)
    region = labels == 0
    assert region[on_leg].mean() >= 0.9 and (~on_leg[region]).mean() <= 0.1
    err = np.linalg.norm(fine.vertices[res.maps[0]] - leg.vertices, axis=1)
    assert np.median(err) <= 2 * mean_spacing(pose1)


def test_nrp_parts_writes_whole_part_labels_and_reports_the_resolution(pose1, tmp_path, capsys):
    """The CLI's parts file holds labels/inverse over every target vertex; --json names the
    resolution searched and each part's region size."""
    import json

    from nrp_core.cli import main

    keep = _top_of(pose1)
    head = subshape(pose1, keep, name="head")
    from nrp_core.mesh import save_mesh

    save_mesh(tmp_path / "head.ply", head.vertices, head.faces)
    out = tmp_path / "parts.npz"
    assert (
        main(
            [
                "--json",
                "parts",
                str(tmp_path / "head.ply"),
                str(CREATURE / "Creature_pose1.ply"),
                "-k",
                "1",
                "-o",
                str(out),
            ]
        )
        == 0
    )
    report = json.loads(capsys.readouterr().out)
    data = np.load(out)
    assert data["labels"].shape == data["inverse"].shape == (pose1.n_original,)
    assert data["target_offsets"].tolist() == [0, pose1.n_original]
    region = data["labels"] == 0
    assert region[keep].mean() >= 0.9 and (~keep[region]).mean() <= 0.1
    assert report["resolution"] == "searched at full resolution" and report["region_sizes"] == [int(region.sum())]


def test_pinched_vertices_are_libigls_non_manifold_vertices(pose1):
    """Faces removed at random leave vertices whose faces form several fans: the vectorised
    check finds exactly the vertices libigl's is_vertex_manifold rejects, and two cones
    touching at their apex are pinched there."""
    from nrp_core.mesh.decimate import pinched_vertices

    rng = np.random.default_rng(5)
    F = pose1.faces[rng.random(pose1.n_faces) > 0.15]
    theirs = ~np.asarray(igl.is_vertex_manifold(F), dtype=bool).reshape(-1)
    ours = pinched_vertices(F, pose1.n_vertices)
    assert theirs.sum() > 20 and np.array_equal(ours[: theirs.size], theirs) and not ours[theirs.size :].any()
    ring = np.arange(6)
    cones = np.concatenate(
        [np.stack([np.zeros(6, int), 1 + ring, 1 + (ring + 1) % 6], 1) + [0, 6 * s, 6 * s] for s in (0, 1)]
    )
    pinched = pinched_vertices(cones, 13)
    assert pinched[0] and pinched.sum() == 1

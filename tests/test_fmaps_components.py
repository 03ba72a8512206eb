"""Multi-component full matching: sub-shapes keep user ids, the body is matched as if alone,
small pieces go to their partner pieces or to -1 with a note."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import icosphere, join_meshes

from nrp_core.mesh import make_shape
from nrp_core.mesh.components import component_areas, main_component, subshape


def _ball(center, radius, level=1):
    V, F = icosphere(level)
    return V * radius + np.asarray(center, float), F


def test_subshape_keeps_user_ids_and_faces():
    V, F = join_meshes(_ball([0, 0, 0], 1.0, 2), _ball([3, 0, 0], 0.2), _ball([-3, 0, 0], 0.3))
    s = make_shape(V, F)
    assert s.n_components == 3
    areas = component_areas(s)
    assert np.isclose(areas.sum(), s.area)
    main = main_component(s)
    keep = s.component_labels == main
    body = subshape(s, keep)
    assert body.n_vertices == int(keep.sum()) and body.n_original == s.n_original
    assert body.n_components == 1 and np.isclose(body.area, areas[main])
    inside = body.original_to_internal >= 0
    # every kept user vertex points at the same coordinates as in the parent
    np.testing.assert_array_equal(
        body.vertices[body.original_to_internal[inside]], s.vertices[s.original_to_internal[inside]]
    )
    np.testing.assert_array_equal(body.internal_to_original, s.internal_to_original[keep])


def _faust(data_dir, name):
    from nrp_core.mesh.io import read_mesh_arrays

    return read_mesh_arrays(data_dir / "faust_r_5k" / "off" / f"{name}.off")


@pytest.mark.data
@pytest.mark.slow
def test_faust_body_with_eyes_and_a_button_on_both_sides(data_dir):
    """FAUST_r tr_reg_010 -> tr_reg_000, each with two small spheres as eyes and a loose
    button, placed at corresponding points (the ground truth's images): the body's map is the
    map of the bare bodies, each eye goes to the same eye, the button to the button; a piece
    only the source has maps to -1 and is named in the result."""
    if not (data_dir / "faust_r_5k").is_dir():
        pytest.skip("FAUST_r is not in the shared data")
    from nrp_core.datasets import bcicp_ground_truth
    from nrp_core.evaluate import evaluate_map
    from nrp_core.match import match_shapes

    root = data_dir / "faust_r_5k"
    Vs, Fs = _faust(data_dir, "tr_reg_010")
    Vt, Ft = _faust(data_dir, "tr_reg_000")
    gt = bcicp_ground_truth(root / "corres" / "tr_reg_010.vts", root / "corres" / "tr_reg_000.vts", len(Vs))
    head = int(np.argmax(Vs[:, 1]))  # FAUST_r is y-up: the top of the head
    anchors = [i for i in np.argsort(-Vs[:, 1]) if gt[i] >= 0]
    src_pts = {"eye_a": None, "eye_b": None, "button": None}
    # two points near the top of the head, well apart in x, and one at mid-height
    top = [i for i in anchors[:400]]
    src_pts["eye_a"] = min(top, key=lambda i: Vs[i, 0])
    src_pts["eye_b"] = max(top, key=lambda i: Vs[i, 0])
    mid = np.flatnonzero((np.abs(Vs[:, 1] - np.median(Vs[:, 1])) < 0.02) & (gt >= 0))
    src_pts["button"] = int(mid[0])
    radius = {"eye_a": 0.012, "eye_b": 0.012, "button": 0.02}
    n_s = make_shape(Vs, Fs).vertex_normals
    n_t = make_shape(Vt, Ft).vertex_normals

    def pieces(V, N, idx):
        return [_ball(V[i] + 0.03 * N[i], radius[k]) for k, i in idx.items()]

    tgt_pts = {k: int(gt[i]) for k, i in src_pts.items()}
    Vs2, Fs2 = join_meshes((Vs, Fs), *pieces(Vs, n_s, src_pts))
    Vt2, Ft2 = join_meshes((Vt, Ft), *pieces(Vt, n_t, tgt_pts))
    src, tgt = make_shape(Vs2, Fs2, "s"), make_shape(Vt2, Ft2, "t")
    assert src.n_components == 4 and tgt.n_components == 4 and head >= 0
    bare = match_shapes(make_shape(Vs, Fs, "s"), make_shape(Vt, Ft, "t"), "full")
    m = match_shapes(src, tgt, "full")
    n = len(Vs)
    np.testing.assert_array_equal(m.target[:n], bare.target)  # the body's map is the bare bodies' map
    err = evaluate_map(m.target[:n], gt, make_shape(Vt, Ft))["mean_error"]
    assert err < 0.03
    nb = len(_ball([0, 0, 0], 1.0)[0])
    for j, k in enumerate(src_pts):  # piece j of the source -> piece j of the target
        images = m.target[n + j * nb : n + (j + 1) * nb]
        lo = len(Vt) + j * nb
        assert np.mean((images >= lo) & (images < lo + nb)) == 1.0, k
    info = m.meta["components"]
    assert len(info["matched"]) == 3 and not info["left_out"]

    # the button only on the source: it is left out (-1) and named, the eyes still pair up
    Vt3, Ft3 = join_meshes((Vt, Ft), *pieces(Vt, n_t, {k: tgt_pts[k] for k in ("eye_a", "eye_b")}))
    m3 = match_shapes(src, make_shape(Vt3, Ft3, "t3"), "full")
    assert (m3.target[n + 2 * nb :] == -1).all()
    assert (m3.target[n : n + 2 * nb] >= len(Vt)).all()
    assert [p["vertices"] for p in m3.meta["components"]["left_out"]] == [nb]


@pytest.mark.data
@pytest.mark.slow
def test_placement_scale_and_units_never_change_the_map(data_dir):
    """FAUST_r tr_reg_010 -> tr_reg_000 with the default pipeline (elastic step on): the
    source rotated, scaled by 1000 and translated, and the target rotated, scaled by 1/1000
    and translated, give exactly the same vertex map as the shapes as stored."""
    if not (data_dir / "faust_r_5k").is_dir():
        pytest.skip("FAUST_r is not in the shared data")
    from scipy.spatial.transform import Rotation

    from nrp_core.match import match_shapes

    Vs, Fs = _faust(data_dir, "tr_reg_010")
    Vt, Ft = _faust(data_dir, "tr_reg_000")
    Q = Rotation.from_euler("xyz", [40, -70, 110], degrees=True).as_matrix()
    plain = match_shapes(make_shape(Vs, Fs), make_shape(Vt, Ft), "full")
    moved = match_shapes(
        make_shape(1000.0 * Vs @ Q.T + [5e3, -2e3, 7e2], Fs), make_shape(0.001 * Vt @ Q + [1.0, 2.0, 3.0], Ft), "full"
    )
    np.testing.assert_array_equal(moved.target, plain.target)
    np.testing.assert_allclose(moved.confidence, plain.confidence, atol=1e-6)


def test_quality_factors_and_the_warning():
    """The score is the product of its factors, each in [0, 1], monotone in its measure; a
    mirrored or undecided map is flagged with the reason, a clear one is not."""
    from nrp_core.fmaps.full.quality import LOW_QUALITY, low_quality_warning, map_quality

    good = map_quality(0.8, 1.0, 0.02)
    assert good["quality"] == pytest.approx(good["orientation"] * good["decisiveness"] * good["stretch"])
    assert good["quality"] > LOW_QUALITY and low_quality_warning({"quality": good}, "a") is None
    mirrored = map_quality(-0.7, 1.0, 0.02)
    assert mirrored["quality"] == 0.0 and "orientation" in low_quality_warning({"quality": mirrored}, "a")
    undecided = map_quality(0.8, 0.02, 0.02)
    assert undecided["quality"] < LOW_QUALITY and "scored almost as well" in low_quality_warning(
        {"quality": undecided}, "a"
    )
    assert map_quality(0.8, None, None)["quality"] == 1.0
    qs = [
        map_quality(c, m, d)["quality"]
        for c, m, d in [(0.2, 0.5, 0.05), (0.4, 0.5, 0.05), (0.4, 0.8, 0.05), (0.4, 0.8, 0.01)]
    ]
    assert qs == sorted(qs)


@pytest.mark.data
@pytest.mark.slow
def test_a_doubtful_map_is_overruled_by_the_reverse_match(data_dir):
    """SHREC'19 dev 14 -> 1 (raised arms onto lowered arms, 15000 onto 4706 vertices): the
    forward map is a confident-looking mistake (65 x100) that scores as undecided; the reverse
    match closes no cycle with it and scores better, so it is kept, turned around."""
    root = data_dir / "shrec19_dev"
    if not root.is_dir():
        pytest.skip("shrec19_dev is not in the shared data")
    from nrp_core.evaluate import evaluate_map
    from nrp_core.match import match_shapes
    from nrp_core.mesh import load_shape

    s, t = load_shape(root / "off" / "14.off"), load_shape(root / "off" / "1.off")
    m = match_shapes(s, t, "full")
    gt = np.load(root / "gt_pairs" / "14_1.npy").astype(np.int64)
    err = evaluate_map(m.target, gt, t)["mean_error"]
    two = m.meta["two_way"]
    assert two["kept"] == "reverse" and two["cycle"] > 0.1 and two["quality_reverse"] > two["quality_forward"]
    assert err < 0.05, err
    assert m.meta["quality"]["quality"] == pytest.approx(two["quality_reverse"])


def test_agreement_both_ways_needs_a_second_opinion_that_closed_the_cycle():
    """Only a recorded reverse match whose cycle came back within MAX_CYCLE counts as agreement
    (the proxied path then spares itself a second pair of proxies)."""
    from nrp_core.fmaps.full.two_way import MAX_CYCLE, agreed_both_ways

    assert not agreed_both_ways({})
    assert not agreed_both_ways({"two_way": None})
    assert agreed_both_ways({"two_way": {"cycle": 0.5 * MAX_CYCLE, "kept": "forward"}})
    assert not agreed_both_ways({"two_way": {"cycle": 2.0 * MAX_CYCLE, "kept": "reverse"}})


@pytest.mark.parametrize("quality", [0.1, 0.9])
def test_the_second_opinion_moves_its_own_share_of_the_progress_bar(quality):
    """The forward match reports over the first FORWARD_SHARE of the bar and the reverse one
    (run for a doubtful map only) over the rest, so the bar never stands still while it runs."""
    from nrp_core.fmaps.full.result import FullResult
    from nrp_core.fmaps.full.two_way import FORWARD_SHARE, with_second_opinion

    V, F = icosphere(2)
    shape = make_shape(V, F, name="ball")

    def solver(source, target, params, progress=None, cache=None):
        for f in (0.0, 0.5, 1.0):
            progress(f, "step")
        n = source.n_vertices
        return FullResult(np.arange(n), np.eye(3), np.zeros(n), {"quality": {"quality": quality}})

    seen = []
    res = with_second_opinion(solver, shape, shape, None, progress=lambda f, m: seen.append((round(f, 6), m)))
    forward = [(0.0, "step"), (round(0.5 * FORWARD_SHARE, 6), "step"), (FORWARD_SHARE, "step")]
    if quality >= 0.5:
        assert seen == forward and "two_way" not in res.meta
    else:
        rev = "second opinion, target onto source: step"
        back = [(FORWARD_SHARE, rev), (round(FORWARD_SHARE + 0.5 * (1 - FORWARD_SHARE), 6), rev), (1.0, rev)]
        assert seen == forward + back and res.meta["two_way"]["kept"] == "forward"

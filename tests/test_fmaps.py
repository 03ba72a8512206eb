"""Functional maps: conversions, exact solve, ZoomOut, full/partial matching on real data."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import icosphere
from conftest import permuted_moved as _permuted_moved

from nrp_core.fmaps import fm_to_p2p, p2p_to_fm, solve_fm, zoomout
from nrp_core.fmaps.chirality import chirality_score, vertex_normals
from nrp_core.fmaps.slanted import estimate_rank, slanted_weight
from nrp_core.fmaps.spectral_shape import spectral
from nrp_core.mesh import make_shape


def _bumpy(subdiv=3):
    V, F = icosphere(subdiv)
    # break the sphere's symmetry so the spectrum is simple and the map unique
    V = V * (1 + 0.25 * V[:, [0]] + 0.15 * V[:, [1]] ** 2 + 0.1 * V[:, [2]] ** 3)
    return V, F


def test_p2p_fm_round_trip_on_identity():
    V, F = _bumpy(3)
    s = make_shape(V, F, "a")
    sp = spectral(s, 30)
    T = np.arange(s.n_vertices)
    C = p2p_to_fm(T, sp.evecs, sp.evecs, sp.mass)
    assert np.allclose(C, np.eye(30), atol=1e-8)
    assert np.array_equal(fm_to_p2p(C, sp.evecs, sp.evecs), T)


@pytest.mark.slow
def test_permuted_rigid_copy_maps_to_itself():
    V, F = _bumpy(3)
    V2, F2, truth = _permuted_moved(V, F)
    from nrp_core.match import match_shapes

    a, b = make_shape(V, F, "a"), make_shape(V2, F2, "b")
    m = match_shapes(a, b, "full", k_final=40, n_samples=400)
    assert m.meta["mode"] == "full"
    exact = np.mean(m.target == truth)
    assert exact > 0.9, exact
    # the remaining ones are neighbours at most: tiny Euclidean error relative to the size
    err = np.linalg.norm(V2[m.target] - V2[truth], axis=1) / b.sqrt_area
    assert err.mean() < 0.01


def test_solve_fm_recovers_known_map_from_descriptors():
    V, F = _bumpy(3)
    V2, F2, truth = _permuted_moved(V, F, seed=1)
    a, b = make_shape(V, F, "a"), make_shape(V2, F2, "b")
    s1, s2 = spectral(a, 20), spectral(b, 20)
    C_true = p2p_to_fm(truth, s1.evecs, s2.evecs, s1.mass)
    D2 = np.random.default_rng(0).normal(size=(b.n_vertices, 40))
    D1 = D2[truth]
    A = s1.evecs.T @ (s1.mass[:, None] * D1)
    B = s2.evecs.T @ (s2.mass[:, None] * D2)
    C = solve_fm(A, B, s1.evals, s2.evals, w_lap=1e-3)
    assert np.linalg.norm(C - C_true) / np.linalg.norm(C_true) < 0.05


def test_chirality_separates_map_from_mirror():
    V, F = _bumpy(3)
    a = make_shape(V, F, "a")
    mirrorV = V * np.array([-1.0, 1.0, 1.0])
    b = make_shape(mirrorV, F[:, ::-1].copy(), "mirror")  # a mirror image, outward-oriented
    sa, sb = spectral(a, 30), spectral(b, 30)
    ident = np.arange(a.n_vertices)
    n_a = vertex_normals(sa.vertices, a.faces)
    n_b = vertex_normals(sb.vertices, b.faces)
    assert chirality_score(ident, sa, sa, a.faces, n_a) > 0.9
    # the vertex-wise identity onto the mirror image reverses orientation
    assert chirality_score(ident, sa, sb, a.faces, n_b) < -0.9


def test_zoomout_keeps_exact_map():
    V, F = _bumpy(3)
    s = make_shape(V, F, "a")
    sp = spectral(s, 40)
    C0 = np.eye(10)
    C, T = zoomout(C0, sp.evecs, sp.evecs, sp.mass, k_final=40)
    assert C.shape == (40, 40)
    assert np.mean(T == np.arange(s.n_vertices)) > 0.99


def test_partial_rank_and_slanted_weight():
    ev_whole = np.arange(1, 51, dtype=float)
    ev_part = 2.0 * np.arange(1, 51, dtype=float)  # half the area: eigenvalues double
    assert estimate_rank(ev_part, ev_whole) == 24
    W = slanted_weight(25, 50, 25)
    assert W[10, 20] == 0.0 and W[10, 5] > W[10, 15] > 0


@pytest.mark.data
@pytest.mark.slow
def test_faust_pair_accuracy(data_dir):
    from nrp_core.datasets import bcicp_ground_truth
    from nrp_core.evaluate import evaluate_map
    from nrp_core.match import match_shapes
    from nrp_core.mesh import load_shape

    root = data_dir / "faust_r_5k"
    a, b = "tr_reg_000", "tr_reg_001"  # same person, two poses
    s, t = load_shape(root / "off" / f"{a}.off"), load_shape(root / "off" / f"{b}.off")
    m = match_shapes(s, t, "full")
    gt = bcicp_ground_truth(root / "corres" / f"{a}.vts", root / "corres" / f"{b}.vts", s.n_original)
    res = evaluate_map(m.target, gt, t)
    # nrp reaches ~1.1 here; a flipped map is ~30, a random one ~50
    assert res["mean_error"] < 0.03, res["mean_error"]


@pytest.mark.data
@pytest.mark.slow
def test_partial_mode_on_a_cut_returns_region_and_unmatched(data_dir):
    from nrp_core.match import match_shapes
    from nrp_core.mesh import load_shape

    root = data_dir / "shrec16_cuts_sample" / "test" / "shapes"
    part, whole = load_shape(root / "cuts-cat1.off"), load_shape(root / "cuts-cat.off")
    m = match_shapes(part, whole, "auto", k_whole=50, n_samples=800)
    assert m.meta["mode"] == "partial"
    region = m.extras["target_region"]
    assert region.shape == (whole.n_original,)
    frac = region.mean()
    ratio = part.area / whole.area
    assert abs(frac - ratio) < 0.25  # region about the part's share of the whole
    assert m.target.min() >= -1 and m.target.max() < whole.n_original


def _mirror_symmetric(subdiv=3):
    """A shape symmetric under x -> -x (bumps in y and z only) and each vertex's mirror partner."""
    from scipy.spatial import cKDTree

    V, F = icosphere(subdiv)
    V = V * np.array([1.0, 0.8, 0.6]) * (1 + 0.25 * V[:, [1]] + 0.1 * V[:, [2]] ** 3)
    d, partner = cKDTree(V).query(V * np.array([-1.0, 1.0, 1.0]))
    assert d.max() < 1e-9  # the icosphere is mirror symmetric, so is the bumped copy
    return V, F, partner


def test_symmetry_scores_rank_map_half_flip_and_flip():
    from nrp_core.fmaps.symmetry_scores import (
        coverage,
        face_normals_areas,
        local_chirality,
        map_score,
        outward_faces,
        smooth_image,
    )

    V, F, partner = _mirror_symmetric(3)
    s = make_shape(V, F, "sym")
    sp = spectral(s, 40)
    f = outward_faces(sp.vertices, s.faces)
    fa = face_normals_areas(sp.vertices, f)[1]
    n = vertex_normals(sp.vertices, s.faces)
    ident = np.arange(s.n_vertices)
    half = np.where(sp.vertices[:, 0] >= 0, ident, partner)  # the x < 0 half mirrored onto the x > 0 half
    scores = {}
    for name, T in (("map", ident), ("half", half), ("flip", partner)):
        img = smooth_image(T, sp.evecs, sp.evecs, sp.mass, sp.mass, sp.vertices, k=30)
        ch, rev, per_face = local_chirality(T, f, img, n, fa)
        cov = coverage(T, sp.mass)
        assert per_face.shape == (s.faces.shape[0],) and np.all(np.abs(per_face) <= 1 + 1e-12)
        scores[name] = (ch, rev, cov, map_score(ch, rev, cov))
    assert scores["map"][0] > 0.9 and scores["map"][1] < 0.05 and scores["map"][2] > 0.999
    # the mirror is a bijection (full coverage) that reverses orientation everywhere
    assert scores["flip"][0] < -0.9 and scores["flip"][1] > 0.95 and scores["flip"][2] > 0.999
    # half mirrored: half the area reversed (within the smoothing of the seam), half the target missed
    assert 0.3 < scores["half"][1] < 0.7 and abs(scores["half"][2] - 0.5) < 0.1
    assert scores["map"][3] > scores["half"][3] > scores["flip"][3]


def test_bijective_zoomout_keeps_exact_map_and_is_consistent():
    from nrp_core.fmaps.zoomout import zoomout_bijective
    from nrp_core.geodesics.fps import farthest_point_samples

    V, F = _bumpy(3)
    V2, F2, truth = _permuted_moved(V, F, seed=2)
    a, b = make_shape(V, F, "a"), make_shape(V2, F2, "b")
    s1, s2 = spectral(a, 40), spectral(b, 40)
    C12 = p2p_to_fm(truth, s1.evecs[:, :10], s2.evecs[:, :10], s1.mass)
    inv = np.argsort(truth)
    C21 = p2p_to_fm(inv, s2.evecs[:, :10], s1.evecs[:, :10], s2.mass)
    # on all vertices the exact map is a fixed point: both directions invert each other
    D12, D21 = zoomout_bijective(C12, C21, s1.evecs, s2.evecs, k_final=40, step=3)
    assert D12.shape == D21.shape == (40, 40)
    assert np.linalg.norm(D12 @ D21 - np.eye(40)) / np.sqrt(40) < 0.02
    assert np.mean(fm_to_p2p(0.5 * (D12 + D21.T), s1.evecs, s2.evecs) == truth) > 0.99
    # on farthest-point samples (sample -> sample maps) the full-resolution map stays the truth
    smp1 = farthest_point_samples(s1.vertices, 300)
    smp2 = farthest_point_samples(s2.vertices, 300)
    E12, E21 = zoomout_bijective(C12, C21, s1.evecs, s2.evecs, k_final=40, step=3, samples1=smp1, samples2=smp2)
    assert np.mean(fm_to_p2p(0.5 * (E12 + E21.T), s1.evecs, s2.evecs) == truth) > 0.9


@pytest.mark.data
@pytest.mark.slow
def test_faust_partly_flipped_pair_is_not_flipped(data_dir):
    """tr_reg_043 -> tr_reg_094 (two people): descriptor ranking picked a map with the upper body
    mirrored (error ~0.30-0.42, 45% of the points nearer their symmetric partner); the
    orientation/coverage score must pick the unflipped candidate."""
    from nrp_core.datasets import bcicp_ground_truth
    from nrp_core.evaluate import evaluate_map
    from nrp_core.match import match_shapes
    from nrp_core.mesh import load_shape

    root = data_dir / "faust_r_5k"
    a, b = "tr_reg_043", "tr_reg_094"
    s, t = load_shape(root / "off" / f"{a}.off"), load_shape(root / "off" / f"{b}.off")
    m = match_shapes(s, t, "full")
    gt = bcicp_ground_truth(root / "corres" / f"{a}.vts", root / "corres" / f"{b}.vts", s.n_original)
    gs = bcicp_ground_truth(root / "corres" / f"{a}.vts", root / "corres" / f"{b}.sym.vts", s.n_original)
    res = evaluate_map(m.target, gt, t, gt_sym=gs)
    assert res["flip_fraction"] < 0.1, res["flip_fraction"]
    assert res["mean_error"] < 0.05, res["mean_error"]


@pytest.mark.slow
def test_large_mesh_path_samples_coverage_and_still_maps_exactly():
    """Above ``n_coverage`` vertices the coverage is measured on samples whose masses add up
    to the target's area, and the large-mesh path (sampled coverage, single-precision final
    conversion) still recovers a permuted rigid copy."""
    from nrp_core.fmaps.full import match_full
    from nrp_core.fmaps.full.screening import coverage_points

    V, F = _bumpy(3)
    V2, F2, truth = _permuted_moved(V, F, seed=3)
    a, b = make_shape(V, F, "a"), make_shape(V2, F2, "b")
    sp1, sp2 = spectral(a, 20), spectral(b, 20)
    i1, i2, m2 = coverage_points(sp1, sp2, 10 * a.n_vertices)  # small: every vertex, exact masses
    assert np.array_equal(i1, np.arange(a.n_vertices)) and np.array_equal(m2, sp2.mass)
    i1, i2, m2 = coverage_points(sp1, sp2, 200)
    assert len(i1) == len(i2) == len(m2) == 200 and len(np.unique(i2)) == 200
    assert m2.sum() == pytest.approx(sp2.mass.sum()) and np.all(m2 > 0)
    r = match_full(a, b, k_final=40, n_samples=300, n_coverage=200)
    assert np.mean(r.T == truth) > 0.9


def test_zoomout_survives_basis_functions_that_vanish_on_every_sample():
    """A multi-component mesh: a small piece's constant function is zero on every sample, so the
    sampled basis is rank-deficient; ZoomOut must fit in the least-squares sense, not fail
    (a singular solve crashed SHREC'19 shape 15, a body with 10 small pieces)."""
    from nrp_core.fmaps.zoomout import solve_upper, zoomout

    rng = np.random.default_rng(0)
    n = 400
    phi = np.linalg.qr(rng.normal(size=(n, 12)))[0]
    samples = np.arange(0, 300)
    phi[samples, 5] = 0.0  # basis function 5 lives only off the samples (the small piece)
    C0 = np.eye(4)
    C = zoomout(C0, phi, phi, np.ones(n), k_final=12, samples1=samples, samples2=samples, return_p2p=False)
    assert C.shape == (12, 12) and np.all(np.isfinite(C))
    # the well-conditioned case is the plain solve, bit for bit
    R = np.triu(rng.normal(size=(6, 6))) + 3 * np.eye(6)
    b = rng.normal(size=(6, 3))
    assert np.array_equal(solve_upper(R, b), np.linalg.solve(R, b))
    R[2, 2] = 0.0
    x = solve_upper(R, b)
    assert np.all(np.isfinite(x)) and np.allclose(R @ x, R @ np.linalg.lstsq(R, b, rcond=None)[0])

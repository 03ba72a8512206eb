"""Partial matching (part -> whole): SHOT initialisation pieces and accuracy on cut shapes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from nrp_core.mesh import make_shape
from tests.conftest import icosphere

REPO = Path(__file__).resolve().parents[1]
SAMPLES = REPO / "sample_scenes" / "data"


def _grid(n: int = 21):
    """Flat unit square, ``n x n`` vertices, triangulated: an open surface with a known border."""
    x, y = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    v = np.c_[x.ravel(), y.ravel(), np.zeros(n * n)]
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    f = np.r_[np.c_[a, b, d], np.c_[a, d, c]]
    return make_shape(v, f, name="grid")


def test_interior_mask_excludes_exactly_the_border_band():
    from nrp_core.fmaps.shot_pairs import interior_mask

    g = _grid()
    m = interior_mask(g, 0.2)
    border_dist = np.min(np.c_[g.vertices[:, :2], 1 - g.vertices[:, :2]], axis=1)
    assert np.array_equal(m, border_dist > 0.2 + 1e-12)


def test_interior_mask_is_all_true_on_a_closed_surface():
    from nrp_core.fmaps.shot_pairs import interior_mask

    v, f = icosphere(2)
    assert interior_mask(make_shape(v, f, name="sphere"), 0.5).all()


def test_shot_agreement_zero_for_identity_and_positive_for_a_shuffle():
    from nrp_core.fmaps.shot_pairs import shot_agreement

    rng = np.random.default_rng(0)
    D = rng.random((200, 352)).astype(np.float32)
    rows = np.arange(200)
    assert shot_agreement(np.arange(200), D, D, rows) == 0.0
    assert shot_agreement(rng.permutation(200), D, D, rows) > 0.5


def test_shot_candidate_on_a_shape_and_itself_is_near_identity():
    """Part = whole: the SHOT C-step alone must recover C ~ diag(+-1) on the low frequencies."""
    from nrp_core.fmaps.partial_init import shot_candidate
    from nrp_core.fmaps.shot_pairs import shot_pair
    from nrp_core.fmaps.spectral_shape import spectral
    from nrp_core.mesh import load_shape

    s = load_shape(SAMPLES / "creature" / "Creature_pose1_partial_cut.ply")
    sp1 = spectral(s, 20)
    Dp, Dw = shot_pair(s, s, 0.05 * s.sqrt_area)
    C = shot_candidate(Dp, Dw, sp1.evecs, sp1.mass, sp1.evecs, sp1.mass, 10, 10, 10.0)
    assert np.min(np.abs(np.diag(C))) > 0.7
    off = C - np.diag(np.diag(C))
    assert np.abs(off).max() < 0.3


def _partial_error(src: str, tgt: str, gt: str) -> tuple[float, object]:
    from nrp_core.evaluate import evaluate_map
    from nrp_core.maps import Map
    from nrp_core.match import match_shapes
    from nrp_core.mesh import load_shape

    s, t = load_shape(SAMPLES / src), load_shape(SAMPLES / tgt)
    m = match_shapes(s, t, "partial")
    res = evaluate_map(m.target, Map.load(SAMPLES / gt).target, t, partial=True)
    return res["mean_error"], m


@pytest.mark.slow
def test_partial_cut_into_another_pose_of_the_sample_creature():
    err, m = _partial_error(
        "creature/Creature_pose1_partial_cut.ply",
        "creature/Creature_pose0.ply",
        "gt/Creature_pose1_partial_cut__Creature_pose0.npz",
    )
    # measured 0.73 x100 with the candidate choice (partial-to-partial map, re-mapped and bent; the best-residual
    # placement alone 1.4; spectral map: 9.6; WKS-only initialisation: 35.9; random ~50)
    assert err < 0.15, err
    assert m.matched_fraction > 0.8


@pytest.mark.slow
def test_partial_cut_of_the_sample_hand_into_another_pose():
    err, m = _partial_error(
        "hand/Hand_pose2_partial_cut.ply", "hand/Hand_pose0.ply", "gt/Hand_pose2_partial_cut__Hand_pose0.npz"
    )
    # measured 0.70 x100 with the candidate choice (the best-residual placement alone 0.8; spectral map: 4.1;
    # WKS-only initialisation: 27.7, flipped)
    assert err < 0.10, err


@pytest.mark.data
@pytest.mark.slow
def test_shrec16_cut_accuracy(data_dir):
    """SHREC'16 cat cut (half the cat, so left/right flips are the failure mode)."""
    from nrp_core.datasets import read_map_0based
    from nrp_core.evaluate import evaluate_map
    from nrp_core.match import match_shapes
    from nrp_core.mesh import load_shape

    root = data_dir / "shrec16_cuts_sample" / "test"
    part, whole = load_shape(root / "shapes" / "cuts-cat1.off"), load_shape(root / "shapes" / "cuts-cat.off")
    m = match_shapes(part, whole, "partial")
    gt = read_map_0based(root / "maps" / "cuts-cat1_cuts-cat.map")
    # geodesic rows on the 10k-vertex whole cost ~1 s per 20 sources: score 400 random part vertices
    keep = np.zeros(gt.size, dtype=bool)
    keep[np.random.default_rng(0).choice(gt.size, 400, replace=False)] = True
    res = evaluate_map(m.target, np.where(keep, gt, -1), whole, partial=False)
    # WKS-only initialisation gave 13.4 x100 (flipped halves); with the SHOT C-step ~0.9-1.4
    assert res["mean_error"] < 0.05, res["mean_error"]


def _rotation(seed: int) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.random(random_state=seed).as_matrix()


def test_batched_kabsch_recovers_rotation_translation_and_scale():
    from nrp_core.fmaps.partial_rigid import _batched_kabsch

    rng = np.random.default_rng(1)
    X = rng.normal(size=(2, 50, 3))
    R = np.stack([_rotation(2), _rotation(3)])
    t = rng.normal(size=(2, 3))
    Y = 1.1 * np.einsum("bmj,bij->bmi", X, R) + t[:, None]
    w = np.ones((2, 50))
    Rs, ts = _batched_kabsch(X, Y, w, (0.5, 2.0))
    assert np.allclose(Rs, 1.1 * R, atol=1e-10) and np.allclose(ts, t, atol=1e-10)
    Rc, _ = _batched_kabsch(X, Y, w, (0.9, 1.05))  # scale clipped to the range
    assert np.allclose(Rc, 1.05 * R, atol=1e-10)
    Rr, _ = _batched_kabsch(X, Y, w)  # rigid: the rotation itself, det +1
    assert np.allclose(Rr, R, atol=1e-10) and np.allclose(np.linalg.det(Rr), 1.0)


def _bumpy_part(seed: int):
    """An asymmetric closed surface, a cut of it (x > 0.2) moved by a random rotation, and the
    cut's vertex ids on the whole."""
    V, F = icosphere(4)
    centres = np.random.default_rng(5).normal(size=(8, 3))
    centres /= np.linalg.norm(centres, axis=1, keepdims=True)
    bumps = np.exp(-np.sum((V[:, None] - centres[None]) ** 2, axis=2) / 0.08) @ np.linspace(0.15, 0.4, 8)
    V = V * np.array([1.0, 0.7, 0.5]) * (1 + bumps[:, None])
    whole = make_shape(V, F, name="bumpy")
    keep_v = V[:, 0] > 0.2
    fk = F[keep_v[F].all(axis=1)]
    ids = np.unique(fk)
    remap = -np.ones(len(V), dtype=np.int64)
    remap[ids] = np.arange(ids.size)
    R = _rotation(seed)
    part = make_shape(V[ids] @ R.T + np.array([3.0, -1.0, 2.0]), remap[fk], name="cut")
    return part, whole, ids


@pytest.mark.slow
def test_rigid_placement_recovers_a_rotated_cut_exactly():
    from nrp_core.fmaps.partial_rigid import rigid_candidate_maps

    part, whole, ids = _bumpy_part(4)
    cands = rigid_candidate_maps(part, whole, n_keep=4)
    best = cands[0]
    assert best["residual"] < 1e-3 and abs(best["scale"] - 1.0) < 0.02
    err = np.linalg.norm(whole.vertices[best["T"]] - whole.vertices[ids], axis=1) / whole.sqrt_area
    assert np.mean(err) < 0.01, np.mean(err)
    # the next distinct placement is worse: the cut is asymmetric
    assert all(c["residual"] >= best["residual"] for c in cands)


@pytest.mark.slow
def test_a_rotated_exact_cut_comes_out_exact_and_is_not_re_mapped():
    """A cut that is a rigid copy of its region: its placement fits everywhere, so it is not
    re-mapped geodesically (on the SHREC'16 cut sample re-mapping moved exact images: error
    0.0002 -> 0.005 x100), and the map is the identity on the cut's vertices."""
    from nrp_core.fmaps.part_candidates import rigid_pool
    from nrp_core.fmaps.partial import match_partial
    from nrp_core.fmaps.partial_rigid import rigid_candidate_maps

    part, whole, ids = _bumpy_part(7)
    pool = rigid_pool(rigid_candidate_maps(part, whole, n_keep=4))
    assert not pool[0].remap and pool[0].trusted.mean() > 0.99
    res = match_partial(part, whole)
    assert np.mean(res.T == ids) > 0.99, np.mean(res.T == ids)


@pytest.mark.data
@pytest.mark.slow
def test_pfarm_scan_part_is_placed_rigidly_and_accurately(data_dir):
    """A PFARM scan cut (different meshing and pose of the scan) into the SMPL template: every
    candidate is scored (the rigid placements and the partial-to-partial map), and the chosen
    one is accurate."""
    from nrp_core.datasets import dataset_pairs
    from nrp_core.evaluate import evaluate_map
    from nrp_core.match import match_shapes
    from nrp_core.mesh import load_shape

    pair = [p for p in dataset_pairs(data_dir, "pfarm") if p.name.startswith("cut-1--19-tr-scan-094")][0]
    s, t = load_shape(pair.source), load_shape(pair.target)
    m = match_shapes(s, t, "partial")
    names = [k for k in m.meta["candidate_scores"] if ":" not in k]
    assert "p2p" in names and sum(k.startswith("rigid") for k in names) >= 8, names
    assert m.meta["chosen"] in names
    gt = pair.ground_truth(s.n_original)
    keep = np.zeros(gt.size, dtype=bool)
    keep[np.random.default_rng(0).choice(gt.size, 300, replace=False)] = True
    res = evaluate_map(m.target, np.where(keep, gt, -1), t, partial=False)
    # measured 1.0 x100 (the spectral map alone: 10.4; the nearest-point baseline 15.5)
    assert res["mean_error"] < 0.04, res["mean_error"]
    assert m.matched_fraction > 0.9


@pytest.mark.slow
def test_rigid_path_returns_the_functional_map_of_its_pointwise_map():
    """The rigid placement's result carries a functional map too (it was empty): the least-squares
    fit of its pointwise map, so ``Phi_part C`` reproduces the whole's low frequencies at T."""
    from nrp_core.fmaps.partial import match_partial

    part, whole, ids = _bumpy_part(4)
    res = match_partial(part, whole)
    assert res.meta["chosen"].startswith("rigid") or res.meta["chosen"] == "p2p", res.meta["chosen"]
    k_part, k_whole = res.C.shape
    assert k_part >= 3 and k_whole == res.meta["k_whole"]
    from nrp_core.fmaps.partial import _rescaled

    sw = _rescaled(whole, k_whole, whole.area)
    sn = _rescaled(part, k_part, whole.area)
    ok = res.T >= 0
    lhs, rhs = (sn.evecs[:, :k_part] @ res.C)[ok, :3], sw.evecs[res.T[ok], :3]
    assert np.linalg.norm(lhs - rhs) < 0.1 * np.linalg.norm(rhs), np.linalg.norm(lhs - rhs) / np.linalg.norm(rhs)

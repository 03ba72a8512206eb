"""Partial-to-partial matching (nrp_core.fmaps.partial2partial, p2p_sparse, p2p_dense)."""

from __future__ import annotations

import numpy as np
import pytest

from nrp_core import datasets
from nrp_core.errors import NRPInputError
from nrp_core.evaluate.metrics import evaluate_map
from nrp_core.fmaps.p2p_dense import components_touching, weighted_nearest
from nrp_core.fmaps.partial2partial import match_partial2partial
from nrp_core.mesh import load_shape, make_shape


def _grid(n: int = 12):
    """A flat ``n x n`` vertex grid, 2 triangles per cell."""
    x, y = np.meshgrid(np.arange(n, dtype=float), np.arange(n, dtype=float), indexing="ij")
    v = np.stack([x.ravel(), y.ravel(), np.zeros(n * n)], axis=1)
    i = np.arange(n - 1)[:, None] * n + np.arange(n - 1)[None, :]
    i = i.ravel()
    f = np.concatenate([np.stack([i, i + n, i + 1], 1), np.stack([i + 1, i + n, i + n + 1], 1)])
    return make_shape(v, f, name="grid")


def _piece(shape, keep: np.ndarray, name: str):
    """The sub-mesh on the faces whose three vertices are in ``keep``; also its vertex ids in ``shape``."""
    f = shape.faces[keep[shape.faces].all(1)]
    used = np.unique(f)
    new = np.full(shape.n_vertices, -1)
    new[used] = np.arange(used.size)
    return make_shape(shape.vertices[used], new[f], name=name), used


def test_weighted_nearest_recovers_a_permutation():
    rng = np.random.default_rng(0)
    A = rng.uniform(0.0, 1.0, (200, 12))
    perm = rng.permutation(200)
    idx, cost = weighted_nearest(A, A[perm], rho=0.5)
    inv = np.argsort(perm)
    assert np.array_equal(idx, inv)
    assert np.allclose(cost, 0.0, atol=1e-9)


def test_weighted_nearest_matches_the_brute_force_cost_in_both_precisions():
    rng = np.random.default_rng(1)
    A = rng.uniform(0.0, 2.0, (300, 9))
    B = rng.uniform(0.0, 2.0, (250, 9))
    W = np.exp(-((A / 0.7) ** 2))
    W /= W.sum(1, keepdims=True)
    full = np.einsum("al,abl->ab", W, (A[:, None, :] - B[None, :, :]) ** 2)  # (300, 250)
    for dtype, tol in ((np.float64, 1e-12), (np.float32, 1e-5)):
        idx, cost = weighted_nearest(A, B, rho=0.7, dtype=dtype)
        assert np.allclose(cost, full.min(1), atol=tol)
        assert np.allclose(full[np.arange(300), idx], full.min(1), atol=tol)


def test_weighted_nearest_ignores_unreachable_landmarks():
    A = np.array([[1.0, np.inf], [2.0, np.inf]])
    B = np.array([[2.0, 5.0], [1.0, 7.0]])
    idx, _ = weighted_nearest(A, B, rho=1.0)
    assert idx.tolist() == [1, 0]


def test_components_touching_keeps_only_seeded_component():
    g = _grid(12)
    x = g.vertices[:, 0]
    mask = (x <= 3) | (x >= 8)  # two strips, not connected inside the mask
    seed = int(np.flatnonzero(x >= 8)[0])
    out = components_touching(g, mask, np.array([seed]), 1)
    assert out[x >= 8].all() and not out[x <= 3].any()
    assert not components_touching(g, mask, np.array([seed]), 2).any()


@pytest.fixture(scope="module")
def smal_pairs():
    d = datasets.find_shared_data("partial_smal")
    if d is None:
        pytest.skip("../shared/data/partial_smal is not present")
    return datasets.dataset_pairs(d, "smal")


@pytest.mark.data
@pytest.mark.slow
def test_two_overlapping_cuts_of_one_piece(smal_pairs):
    """Two cuts of one real SMAL piece, overlapping on a known band: exact ground truth."""
    whole = load_shape(smal_pairs[60].source)
    ax = np.argmax(np.ptp(whole.vertices, axis=0))
    c = whole.vertices[:, ax]
    lo, hi = np.quantile(c, [0.35, 0.7])
    a, ia = _piece(whole, c <= hi, "a")
    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # target rigidly moved
    b0, ib = _piece(whole, c >= lo, "b")
    b = make_shape(b0.vertices @ rot.T + 0.3, b0.faces, name="b")
    pos = np.full(whole.n_vertices, -1)
    pos[ib] = np.arange(ib.size)
    gt_int = pos[ia]  # a vertex -> b vertex, -1 off the overlap
    gt = np.full(a.n_original, -1)
    gt[a.internal_to_original] = np.where(gt_int >= 0, b.internal_to_original[np.maximum(gt_int, 0)], -1)
    r = match_partial2partial(a, b)
    T = a.vertex_map_to_original(r.T, b)
    region = b.values_to_original(r.target_region.astype(np.uint8), fill=0).astype(bool)
    res = evaluate_map(T, gt, b, partial=True, pred_target_region=region)
    assert res["overlap"]["iou"] >= 0.8
    assert res["target_overlap"]["iou"] >= 0.8
    assert res["mean_error"] <= 0.04  # same surface: only landmark-embedding error
    assert np.mean(r.T[gt_int < 0] >= 0) < 0.1  # few vertices off the overlap get a match


@pytest.mark.data
@pytest.mark.slow
def test_real_pair_meets_the_issue_bar(smal_pairs):
    """A dog-dog pair of partial_smal/train (different cuts, different dogs)."""
    p = smal_pairs[60]
    s, t = load_shape(p.source), load_shape(p.target)
    gt = p.ground_truth(s.n_original)
    r = match_partial2partial(s, t)
    T = s.vertex_map_to_original(r.T, t)
    res = evaluate_map(T, gt, t, partial=True)
    assert res["overlap"]["iou"] >= 0.75
    assert 100 * res["mean_error"] <= 8.0
    assert np.all((r.confidence > 0) == (r.T >= 0))


def test_bad_radii_raise():
    g = _grid(10)
    with pytest.raises(NRPInputError, match="shot_radii"):
        match_partial2partial(g, g, shot_radii=(0.1, -0.2))

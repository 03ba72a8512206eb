"""Elastic refinement: a jittered map of a bent, permuted copy is pulled back to the truth."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import icosphere

from nrp_core.errors import NRPInputError
from nrp_core.fmaps.elastic import elastic_refine
from nrp_core.mesh import make_shape
from nrp_core.mesh.neighbourhoods import adjacency


def _bumpy(subdiv=4):
    V, F = icosphere(subdiv)
    return V * (1 + 0.25 * V[:, [0]] + 0.15 * V[:, [1]] ** 2 + 0.1 * V[:, [2]] ** 3), F


def _bent_permuted(V, F, seed=0, scale=2.0):
    """An isometry-like bend (rotation growing along x), a permutation, a rigid motion and a
    scale: ``(V2, F2, truth)`` with ``truth[i]`` the target vertex of source vertex ``i``."""
    rng = np.random.default_rng(seed)
    a = 0.6 * V[:, 0]
    c, s = np.cos(a), np.sin(a)
    B = np.stack([V[:, 0], c * V[:, 1] - s * V[:, 2], s * V[:, 1] + c * V[:, 2]], axis=1)
    perm = rng.permutation(V.shape[0])
    inv = np.argsort(perm)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    Q *= np.sign(np.linalg.det(Q))
    return scale * B[perm] @ Q.T + 1.0, inv[F], inv


def _jittered(truth, F2, n2, rings, seed):
    """The true map with each image moved to a random vertex up to ``rings`` rings away."""
    rng = np.random.default_rng(seed)
    edges = np.unique(np.sort(np.concatenate([F2[:, [0, 1]], F2[:, [1, 2]], F2[:, [2, 0]]]), axis=1), axis=0)
    Adj = adjacency(edges, n2)
    T = truth.copy()
    for _ in range(rings):
        nbrs = Adj[T]
        pick = (rng.random(T.shape[0]) * np.diff(nbrs.indptr)).astype(int)
        T = nbrs.indices[nbrs.indptr[:-1] + pick]
    return T


def _error(T, truth, V2, b):
    return np.linalg.norm(V2[T] - V2[truth], axis=1).mean() / b.sqrt_area


def _moved_permuted(V, F, seed=0, scale=2.0):
    """A scaled rigid copy with permuted vertices: ``(V2, F2, truth)``."""
    rng = np.random.default_rng(seed)
    perm = rng.permutation(V.shape[0])
    inv = np.argsort(perm)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    Q *= np.sign(np.linalg.det(Q))
    return scale * V[perm] @ Q.T + 1.0, inv[F], inv


@pytest.mark.slow
def test_jittered_map_of_a_moved_copy_is_recovered_exactly():
    """An isometry (scaled rigid motion): the true map has zero ARAP energy and lies on the
    target, so up to three rings of jitter on every image are undone."""
    V, F = _bumpy()
    V2, F2, truth = _moved_permuted(V, F)
    a, b = make_shape(V, F, "a"), make_shape(V2, F2, "b")
    T0 = _jittered(truth, F2, b.n_vertices, rings=3, seed=1)
    assert np.mean(T0 == truth) < 0.1
    res = elastic_refine(a, b, T0)
    assert np.mean(res.T == truth) > 0.99
    assert res.distortion < 0.01 and res.gap < 0.005


@pytest.mark.slow
def test_jittered_map_of_a_twisted_copy_is_pulled_towards_the_truth():
    """A twist stretches the surface, so the fit cannot be exact, but it still removes most
    of two rings of jitter."""
    V, F = _bumpy()
    V2, F2, truth = _bent_permuted(V, F)
    a, b = make_shape(V, F, "a"), make_shape(V2, F2, "b")
    T0 = _jittered(truth, F2, b.n_vertices, rings=2, seed=1)
    res = elastic_refine(a, b, T0)
    before, after = _error(T0, truth, V2, b), _error(res.T, truth, V2, b)
    assert after < 0.5 * before, (before, after)
    assert np.mean(res.T == truth) > 2 * np.mean(T0 == truth)


def test_distortion_is_higher_for_a_twisted_map_than_for_the_true_one():
    """The finalist round's test: the same source laid onto the target through a map that
    swaps two halves must stretch more than through the true map."""
    V, F = _bumpy(3)
    V2, F2, truth = _moved_permuted(V, F, seed=4)
    a, b = make_shape(V, F, "a"), make_shape(V2, F2, "b")
    wrong = truth.copy()
    upper = V[:, 2] > 0.3  # the cap above z = 0.3 mapped onto its own image turned by 90 degrees
    turned = V[upper] @ np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]).T
    from scipy.spatial import cKDTree

    wrong[upper] = truth[cKDTree(V).query(turned)[1]]
    assert elastic_refine(a, b, wrong).distortion > 3 * elastic_refine(a, b, truth).distortion + 0.01


def test_exact_map_stays_exact_and_source_scale_does_not_matter():
    V, F = _bumpy(3)
    V2, F2, truth = _moved_permuted(V, F, seed=2)
    b = make_shape(V2, F2, "b")
    small, large = make_shape(V, F, "a"), make_shape(1000.0 * V + 5.0, F, "a")
    r1, r2 = elastic_refine(small, b, truth), elastic_refine(large, b, truth)
    assert np.mean(r1.T == truth) > 0.99
    assert np.array_equal(r1.T, r2.T)


def test_incomplete_map_is_refused_with_a_fix():
    V, F = _bumpy(2)
    a = make_shape(V, F, "a")
    T = np.arange(a.n_vertices)
    T[3] = -1
    with pytest.raises(NRPInputError, match="Fix"):
        elastic_refine(a, a, T)


@pytest.mark.data
@pytest.mark.parametrize(
    "a, b", [("tr_reg_074", "tr_reg_099"), ("tr_reg_007", "tr_reg_049"), ("tr_reg_017", "tr_reg_066")]
)
@pytest.mark.slow
def test_faust_pairs_that_ended_partly_flipped(data_dir, a, b):
    """Three FAUST_r test pairs whose chosen map was partly flipped (21.2, 27.5 and 37.2 x100
    per sqrt(area) on all 300 pairs, session 5). The elastic distortion in the finalist score
    picks the right finalist on the first two (now 2.0 and 4.0); the re-solve from 8 landmarks
    adds the right candidate on the third (now 2.6)."""
    from nrp_core.datasets import bcicp_ground_truth
    from nrp_core.evaluate import evaluate_map
    from nrp_core.match import match_shapes
    from nrp_core.mesh import load_shape

    root = data_dir / "faust_r_5k"
    s, t = load_shape(root / "off" / f"{a}.off"), load_shape(root / "off" / f"{b}.off")
    m = match_shapes(s, t, "full")
    gt = bcicp_ground_truth(root / "corres" / f"{a}.vts", root / "corres" / f"{b}.vts", s.n_original)
    assert evaluate_map(m.target, gt, t)["mean_error"] < 0.05


def test_weight_vertices_scales_the_data_as_if_the_source_had_that_many_vertices():
    """``weight_vertices=N`` on an n-vertex source is the data-weight schedule times N / n
    (anchors and point-to-plane alike), and changes nothing at or above n."""
    V, F = _bumpy(3)
    V2, F2, truth = _bent_permuted(V, F)
    a, b = make_shape(V, F, "a"), make_shape(V2, F2, "b")
    T0 = _jittered(truth, F2, b.n_vertices, rings=2, seed=1)
    n = a.n_vertices
    plain = elastic_refine(a, b, T0)
    same = elastic_refine(a, b, T0, weight_vertices=n)
    assert np.array_equal(plain.deformed, same.deformed) and np.array_equal(plain.T, same.T)
    fifth = elastic_refine(a, b, T0, weight_vertices=n // 5)
    f = (n // 5) / n
    scaled = elastic_refine(a, b, T0, data_weights=(0.2 * f, 1.0 * f, 5.0 * f))
    assert np.allclose(fifth.deformed, scaled.deformed, atol=1e-9 * b.sqrt_area)
    assert not np.allclose(fifth.deformed, plain.deformed, atol=1e-6 * b.sqrt_area)

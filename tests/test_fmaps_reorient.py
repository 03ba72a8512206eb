"""Re-oriented candidates and the SHOT agreement score of the full matcher."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import icosphere
from test_fmaps import _bumpy, _permuted_moved

from nrp_core.fmaps.conversions import fm_to_p2p
from nrp_core.fmaps.energies import normalised_pairs, orientation_operator
from nrp_core.fmaps.reorient import landmark_heat_coefficients, reoriented_map
from nrp_core.fmaps.shot_seeds import sample_descriptors, shot_agreement
from nrp_core.fmaps.spectral_shape import descriptors, spectral
from nrp_core.fmaps.zoomout import zoomout
from nrp_core.geodesics.fps import farthest_point_samples
from nrp_core.mesh import make_shape


def _mirror_symmetric(subdiv=4):
    """A bumpy closed surface with exactly one reflective symmetry, x -> -x (and the vertex
    permutation that realises it)."""
    V, F = icosphere(subdiv)
    V = V * (1 + 0.25 * V[:, [1]] + 0.15 * V[:, [2]] ** 3 + 0.2 * V[:, [0]] ** 2)
    from scipy.spatial import cKDTree

    mirror = cKDTree(V).query(V * np.array([-1.0, 1.0, 1.0]))[1]
    return V, F, mirror


def test_heat_kernel_coefficients_peak_at_their_landmark_and_decay_with_distance():
    V, F = _bumpy(4)
    sp = spectral(make_shape(V, F, "a"), 60)
    lm = np.array([0, 100, 500])
    H = sp.evecs @ landmark_heat_coefficients(sp.evals, sp.evecs, lm, (0.005, 0.02))  # (n, 6)
    assert H.shape == (V.shape[0], 6)
    for j in range(6):
        l = lm[j % 3]
        assert int(np.argmax(H[:, j])) == l
        d = np.linalg.norm(sp.vertices - sp.vertices[l], axis=1)
        near, far = H[d < np.quantile(d, 0.05), j].mean(), H[d > np.quantile(d, 0.5), j].mean()
        assert near > 10 * abs(far)
    # the longer time spreads further: lower peak, same mass
    assert np.all(H[lm, 3:].max(0) < H[lm, :3].max(0))


@pytest.mark.slow
def test_reoriented_map_picks_the_orientation_preserving_map_when_landmarks_allow_both():
    """Landmarks on the symmetry plane are kept by the right map and by its mirror alike;
    the orientation-preserving term must choose the right one."""
    V, F, mirror = _mirror_symmetric(4)
    V2, F2, truth = _permuted_moved(V, F, seed=5, scale=1.7)
    a, b = make_shape(V, F, "a"), make_shape(V2, F2, "b")
    assert np.mean(np.linalg.norm(V[mirror] * [-1, 1, 1] - V, axis=1)) < 1e-6
    sp1, sp2 = spectral(a, 60), spectral(b, 60)
    on_plane = np.flatnonzero(np.abs(V[:, 0]) < 1e-9)
    lm1 = on_plane[farthest_point_samples(V[on_plane], 6)]
    assert np.array_equal(truth[mirror[lm1]], truth[lm1])  # the mirror keeps them too
    D1, D2 = descriptors(sp1, sp2)
    k = 30
    P1, P2 = sp1.evecs[:, :k], sp2.evecs[:, :k]
    A, B = P1.T @ (sp1.mass[:, None] * D1), P2.T @ (sp2.mass[:, None] * D2)
    nrm = np.linalg.norm(A, axis=0) + np.linalg.norm(B, axis=0)
    A, B = A / nrm, B / nrm
    sel = np.linspace(0, D1.shape[1] - 1, 10).astype(int)
    O1 = orientation_operator(sp1.vertices, F, P1, sp1.mass, P1 @ A[:, sel])
    O2 = orientation_operator(sp2.vertices, F2, P2, sp2.mass, P2 @ B[:, sel])
    orient = normalised_pairs(O1, O2)
    C = reoriented_map(A, B, sp1, sp2, lm1, truth[lm1], orient)
    C = zoomout(C, sp1.evecs, sp2.evecs, sp1.mass, k_final=60, return_p2p=False)
    T = fm_to_p2p(C, sp1.evecs, sp2.evecs)
    to_truth = np.linalg.norm(V2[T] - V2[truth], axis=1).mean() / b.sqrt_area
    to_mirror = np.linalg.norm(V2[T] - V2[truth[mirror]], axis=1).mean() / b.sqrt_area
    assert to_truth < 0.02 and to_mirror > 0.1, (to_truth, to_mirror)


def test_shot_agreement_is_high_for_the_true_map_and_low_for_its_mirror():
    V, F, mirror = _mirror_symmetric(4)
    V2, F2, truth = _permuted_moved(V, F, seed=1, scale=0.5)
    a, b = make_shape(V, F, "a"), make_shape(V2, F2, "b")
    s1 = farthest_point_samples(V, 400)
    s2 = truth[s1]  # target samples: the true images, so both maps below land on samples
    desc = sample_descriptors(a, b, s1, s2, (0.06, 0.1))
    pos = {int(v): i for i, v in enumerate(s2)}
    # the mirror map sends sample i to the image of its mirror vertex, nearest target sample
    from scipy.spatial import cKDTree

    Tm = cKDTree(V2[s2]).query(V2[truth[mirror[s1]]])[1]
    right = shot_agreement(np.array([pos[int(v)] for v in truth[s1]]), desc)
    wrong = shot_agreement(Tm, desc)
    rand = shot_agreement(np.random.default_rng(0).permutation(len(s1)), desc)
    # SHOT histograms of a smooth surface are alike (a random map still scores ~0.96), so the
    # margin is small in absolute terms but far above the true map's shortfall from 1
    assert right > 0.99, right
    assert wrong < right - 0.03 and rand < right - 0.03, (right, wrong, rand)


@pytest.mark.data
@pytest.mark.parametrize("a,b", [("tr_reg_047", "tr_reg_099"), ("tr_reg_016", "tr_reg_032")])
@pytest.mark.slow
def test_faust_pairs_that_ended_in_a_half_turn(data_dir, a, b):
    """Before re-oriented candidates and the finalist round these two pairs were matched
    half a turn about the body axis (58.1 and 59.2 x100 per sqrt(area); measured on all 300
    test pairs); now 2.1 and 2.4."""
    from nrp_core.datasets import bcicp_ground_truth
    from nrp_core.evaluate import evaluate_map
    from nrp_core.match import match_shapes
    from nrp_core.mesh import load_shape

    root = data_dir / "faust_r_5k"
    s, t = load_shape(root / "off" / f"{a}.off"), load_shape(root / "off" / f"{b}.off")
    m = match_shapes(s, t, "full")
    gt = bcicp_ground_truth(root / "corres" / f"{a}.vts", root / "corres" / f"{b}.vts", s.n_original)
    assert evaluate_map(m.target, gt, t)["mean_error"] < 0.04

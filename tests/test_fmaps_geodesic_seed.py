"""Pose-independent seeds of the full matcher (SHOT matches kept by geodesic consistency)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import icosphere, permuted_moved

from nrp_core.fmaps.geodesic_seed import geodesic_seed_maps
from nrp_core.fmaps.map_orientation import orientation_score
from nrp_core.mesh import make_shape


def _asymmetric_blob(subdiv=4):
    V, F = icosphere(subdiv)
    V = V * (1 + 0.3 * V[:, [0]] + 0.2 * V[:, [1]] ** 2 + 0.15 * V[:, [2]] ** 3 + 0.1 * V[:, [0]] * V[:, [1]])
    return V, F


@pytest.mark.parametrize("scale", [1.0, 2.5])
@pytest.mark.slow
def test_seed_of_a_moved_copy_is_close_to_the_truth_and_keeps_orientation(scale):
    """Supports and tolerances are relative to each shape's size, so a copy 2.5 x larger is
    matched as well as a same-size one."""
    V, F = _asymmetric_blob()
    V2, F2, truth = permuted_moved(V, F, scale=scale)
    a, b = make_shape(V, F, "a"), make_shape(V2, F2, "b")
    seeds = geodesic_seed_maps(a, b)
    assert 1 <= len(seeds) <= 2
    T = seeds[0]
    assert T.shape == (a.n_vertices,) and T.dtype == np.int64 and (T >= 0).all()
    err = np.linalg.norm(b.vertices[T] - b.vertices[truth], axis=1) / b.sqrt_area
    assert np.mean(err) < 0.01, np.mean(err)  # measured 0.0 and 0.0004; the mean edge is 0.03
    assert orientation_score(a, b, T)[0] > 0.9


@pytest.mark.slow
def test_mirror_image_gets_no_seed_that_reverses_orientation():
    """Against a mirrored copy the true correspondence reverses orientation; every seed
    returned keeps it (the mirrored hypotheses are dropped, not returned as maps)."""
    V, F = _asymmetric_blob()
    Vm = V * np.array([-1.0, 1.0, 1.0])
    a, b = make_shape(V, F, "a"), make_shape(Vm, F[:, ::-1].copy(), "mirror")
    assert orientation_score(a, b, np.arange(a.n_vertices))[0] < 0.05  # the truth reverses it
    seeds = geodesic_seed_maps(a, b)
    for T in seeds:
        assert orientation_score(a, b, T)[0] >= 0.5
        # not the (orientation-reversing) truth: measured 0.27 sqrt(area) away from it on average
        assert np.mean(np.linalg.norm(b.vertices[T] - b.vertices, axis=1)) / b.sqrt_area > 0.1


def test_point_clouds_get_no_seed():
    V, F = _asymmetric_blob(3)
    a, b = make_shape(V, F, "a"), make_shape(V * 1.1, None, "cloud")
    assert geodesic_seed_maps(a, b) == []
    assert geodesic_seed_maps(b, a) == []


@pytest.mark.data
@pytest.mark.parametrize("a,b", [("tr_reg_032", "tr_reg_096"), ("tr_reg_024", "tr_reg_043")])
@pytest.mark.slow
def test_faust_pairs_that_no_spectral_candidate_got_right(data_dir, a, b):
    """Every spectral candidate of these pairs ends on a half-turn (56.4 and 52.4 x100 per
    sqrt(area) on all 300 test pairs, session 6); with the geodesic seeds among the finalists
    2.97 and 2.12. ``024 -> 043``: the two strongest match hypotheses are mirrors, the third a
    half-turn; the fourth, right one keeps orientation best."""
    from nrp_core.datasets import bcicp_ground_truth
    from nrp_core.evaluate import evaluate_map
    from nrp_core.match import match_shapes
    from nrp_core.mesh import load_shape

    root = data_dir / "faust_r_5k"
    s, t = load_shape(root / "off" / f"{a}.off"), load_shape(root / "off" / f"{b}.off")
    m = match_shapes(s, t, "full")
    gt = bcicp_ground_truth(root / "corres" / f"{a}.vts", root / "corres" / f"{b}.vts", s.n_original)
    assert evaluate_map(m.target, gt, t)["mean_error"] < 0.04

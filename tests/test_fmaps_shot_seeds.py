"""SHOT seeds of the full matcher: nearest-neighbour ratio, seed maps, float32 screening."""

from __future__ import annotations

import numpy as np
import pytest
from test_fmaps import _bumpy, _permuted_moved

from nrp_core.fmaps.conversions import fm_to_p2p, nearest_rows
from nrp_core.fmaps.shot_seeds import shot_seed_maps, two_nearest_ratio
from nrp_core.fmaps.spectral_shape import spectral
from nrp_core.fmaps.zoomout import zoomout
from nrp_core.geodesics.fps import farthest_point_samples
from nrp_core.mesh import make_shape


def test_two_nearest_ratio_matches_brute_force():
    rng = np.random.default_rng(3)
    q, d = rng.normal(size=(300, 7)), rng.normal(size=(500, 7))
    idx, ratio = two_nearest_ratio(q, d, block=128)
    dist = np.linalg.norm(q[:, None, :] - d[None, :, :], axis=2)
    srt = np.sort(dist, axis=1)
    assert np.array_equal(idx, np.argmin(dist, axis=1))
    assert np.allclose(ratio, srt[:, 0] / srt[:, 1], rtol=1e-6)
    # a query that sits on a data row is maximally distinctive
    idx0, ratio0 = two_nearest_ratio(d[:5], d)
    assert np.array_equal(idx0, np.arange(5)) and np.all(ratio0 < 1e-6)


def test_float32_nearest_rows_agree_with_float64_on_separated_data():
    rng = np.random.default_rng(4)
    data = rng.normal(size=(2000, 60))
    query = data[rng.integers(0, 2000, 700)] + 1e-3 * rng.normal(size=(700, 60))
    i64, d64 = nearest_rows(query, data)
    i32, d32 = nearest_rows(query, data, dtype=np.float32)
    assert np.array_equal(i64, i32)
    assert np.allclose(d32, d64, atol=1e-2)


@pytest.mark.slow
def test_shot_seeds_recover_a_rigid_permuted_copy():
    """SHOT is invariant to rigid motion and scale-free in sqrt(area) units: on a permuted,
    rotated, scaled copy every seed map, refined by ZoomOut, must land on the truth."""
    V, F = _bumpy(4)
    V2, F2, truth = _permuted_moved(V, F, seed=2, scale=2.5)
    a, b = make_shape(V, F, "a"), make_shape(V2, F2, "b")
    sp1, sp2 = spectral(a, 40), spectral(b, 40)
    s1 = farthest_point_samples(sp1.vertices, 600)
    s2 = farthest_point_samples(sp2.vertices, 600)
    seeds = shot_seed_maps(a, b, sp1.evecs, sp2.evecs, s1, s2)
    assert len(seeds) >= 3
    for seed, C in seeds:
        k = seed[1]
        assert C.shape == (k, k)
        C40 = zoomout(C, sp1.evecs, sp2.evecs, sp1.mass, k_final=40, samples1=s1, samples2=s2, return_p2p=False)
        T = fm_to_p2p(C40, sp1.evecs, sp2.evecs)
        err = np.linalg.norm(V2[T] - V2[truth], axis=1) / b.sqrt_area
        assert np.median(err) < 0.02, (seed, float(np.median(err)))


def test_shot_seeds_are_not_mirror_symmetric():
    """A mirror image is a different shape for SHOT (right-handed frames): the seed map of a
    shape onto its mirror must not be the mirror correspondence itself, while the seed map
    onto a rotated copy is (test above). Measured as the fraction of seed matches that hit the
    true mirror partner, which must stay well below the rigid case."""
    V, F = _bumpy(4)
    Vm = V * np.array([-1.0, 1.0, 1.0])  # mirror; flip faces to keep outward orientation
    a, am = make_shape(V, F, "a"), make_shape(Vm, F[:, ::-1], "am")
    ar = make_shape(V @ np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]]).T, F, "ar")
    from nrp_core.fmaps.shot_seeds import shot_on_samples

    s = farthest_point_samples(V, 500)
    D = shot_on_samples(a, s, 0.1)
    hit_rigid = np.mean(nearest_rows(D, shot_on_samples(ar, s, 0.1))[0] == np.arange(len(s)))
    hit_mirror = np.mean(nearest_rows(D, shot_on_samples(am, s, 0.1))[0] == np.arange(len(s)))
    assert hit_rigid > 0.9, hit_rigid
    assert hit_mirror < 0.5 * hit_rigid, (hit_mirror, hit_rigid)


@pytest.mark.data
@pytest.mark.parametrize("a,b", [("tr_reg_033", "tr_reg_032"), ("tr_reg_046", "tr_reg_044")])
@pytest.mark.slow
def test_faust_pairs_the_old_candidate_choice_got_wrong(data_dir, a, b):
    """tr_reg_033 -> tr_reg_032: every WKS/sign candidate ends at 7.8-79 x100 (measured); the
    SHOT seeds reach the right map (~1.7). tr_reg_046 -> tr_reg_044: a limb-swapped candidate
    (56 x100) out-scored the right one (2.7) on orientation/coverage alone; the spectral
    residual term must reject it."""
    from nrp_core.datasets import bcicp_ground_truth
    from nrp_core.evaluate import evaluate_map
    from nrp_core.match import match_shapes
    from nrp_core.mesh import load_shape

    root = data_dir / "faust_r_5k"
    s, t = load_shape(root / "off" / f"{a}.off"), load_shape(root / "off" / f"{b}.off")
    m = match_shapes(s, t, "full")
    gt = bcicp_ground_truth(root / "corres" / f"{a}.vts", root / "corres" / f"{b}.vts", s.n_original)
    assert evaluate_map(m.target, gt, t)["mean_error"] < 0.04


def test_nearest_rows_is_the_exact_argmin_across_blocks():
    """The blocked BLAS search equals the plain argmin of all pairwise distances (any block size)."""
    rng = np.random.default_rng(11)
    data = rng.normal(size=(300, 25))
    query = rng.normal(size=(170, 25))
    dist = np.linalg.norm(query[:, None, :] - data[None, :, :], axis=2)
    for block in (7, 64, 2048, None):
        idx, d = nearest_rows(query, data, block=block)
        assert np.array_equal(idx, np.argmin(dist, axis=1))
        assert np.allclose(d, dist.min(axis=1), atol=1e-9)


def test_distance_block_rows_fits_the_budget():
    """Default blocks: a power of two in [64, 2048] whose distance block fits 16 MiB when it can."""
    from nrp_core.fmaps.conversions import BLOCK_BYTES, distance_block_rows

    for n_data, itemsize in [(1000, 4), (5000, 4), (5000, 8), (50000, 4), (10**7, 8), (1, 8)]:
        rows = distance_block_rows(n_data, itemsize)
        assert 64 <= rows <= 2048 and rows & (rows - 1) == 0
        assert rows * n_data * itemsize <= BLOCK_BYTES or rows == 64
        assert rows == 2048 or 2 * rows * n_data * itemsize > BLOCK_BYTES

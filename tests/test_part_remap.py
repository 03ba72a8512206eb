"""Part -> whole maps: geodesic re-mapping from trusted landmarks, completion, size ratio, candidate choice."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from nrp_core.errors import NRPInputError
from nrp_core.maps import Map
from nrp_core.mesh import load_shape, make_shape

SAMPLES = Path(__file__).resolve().parents[1] / "sample_scenes" / "data"


def _creature_cut():
    """The sample creature's partial cut (pose 1) and the whole creature in pose 0, with the
    ground-truth map in internal ids, ``gt (n_part,) int64``."""
    part = load_shape(SAMPLES / "creature" / "Creature_pose1_partial_cut.ply")
    whole = load_shape(SAMPLES / "creature" / "Creature_pose0.ply")
    gt_orig = Map.load(SAMPLES / "gt" / "Creature_pose1_partial_cut__Creature_pose0.npz").target
    gt = whole.original_to_internal_indices(gt_orig[part.internal_to_original])
    assert (gt >= 0).all()
    return part, whole, gt


def _euclid_error(whole, T, gt, rows):
    return float(np.mean(np.linalg.norm(whole.vertices[T[rows]] - whole.vertices[gt[rows]], axis=1)) / whole.sqrt_area)


@pytest.mark.slow
def test_geodesic_remap_recovers_the_untrusted_half_of_a_posed_part():
    """Half the map is right (trusted), the other half scrambled: re-mapping by geodesic
    distances to landmarks on the trusted half puts the scrambled half back, in another pose."""
    from nrp_core.fmaps.part_remap import geodesic_remap

    part, whole, gt = _creature_cut()
    x = part.vertices[:, 0]
    trusted = x < np.median(x)
    T = gt.copy()
    bad = np.flatnonzero(~trusted)
    T[bad] = np.random.default_rng(0).choice(whole.n_vertices, bad.size)
    before = _euclid_error(whole, T, gt, bad)
    T2 = geodesic_remap(part, whole, T, trusted)
    after = _euclid_error(whole, T2, gt, bad)
    assert before > 0.3, before
    # measured 0.009 on the scrambled half, 0.005 on the trusted one (mean edge length 0.022 sqrt(area))
    assert after < 0.03, after
    assert _euclid_error(whole, T2, gt, np.flatnonzero(trusted)) < 0.03


def test_geodesic_remap_keeps_a_map_with_too_few_trusted_vertices_and_refuses_an_incomplete_one():
    from nrp_core.fmaps.part_remap import geodesic_remap

    part, whole, gt = _creature_cut()
    trusted = np.zeros(part.n_vertices, bool)
    trusted[:5] = True
    assert np.array_equal(geodesic_remap(part, whole, gt, trusted), gt)
    T = gt.copy()
    T[0] = -1
    with pytest.raises(NRPInputError, match="complete"):
        geodesic_remap(part, whole, T, np.ones(part.n_vertices, bool))


def test_fill_unmatched_takes_the_nearest_matched_vertex_and_refuses_an_empty_map():
    from nrp_core.fmaps.part_remap import fill_unmatched

    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [5, 5, 0], [6, 5, 0]], float)
    shape = make_shape(v, np.array([[0, 1, 2], [1, 3, 4]]), name="five")
    out = fill_unmatched(shape, np.array([7, -1, -1, 9, -1]))
    assert out.tolist() == [7, 7, 7, 9, 9]
    with pytest.raises(NRPInputError, match="matches no vertex"):
        fill_unmatched(shape, np.full(5, -1))


def test_map_scale_is_the_size_ratio_of_a_scaled_copy():
    from nrp_core.fmaps.part_remap import map_scale

    part, whole, gt = _creature_cut()
    big = make_shape(whole.vertices * 1.7 + 3.0, whole.faces, name="big")
    ratio = map_scale(part, big, gt) / map_scale(part, whole, gt)
    assert abs(ratio - 1.7) < 1e-9


@pytest.mark.slow
def test_candidate_choice_prefers_the_right_map_over_a_turned_one_and_refines_it():
    """A pool with the true map and the same part turned half a turn about the vertical
    axis (a proper rotation, so a rigid placement could produce it): the SHOT agreement picks
    the true one, and the elastic fit keeps it right."""
    from nrp_core.fmaps.part_candidates import PartCandidate, choose_part_map

    part, whole, gt = _creature_cut()
    ok = np.ones(part.n_vertices, bool)
    V = whole.vertices
    c = V.mean(0)
    turned = (V[gt] - c) * np.array([-1.0, 1.0, -1.0]) + c  # half-turn about y
    from scipy.spatial import cKDTree

    T_turned = cKDTree(V).query(turned)[1].astype(np.int64)
    pool = [PartCandidate("turned", T_turned, ok, 1.0), PartCandidate("true", gt, ok, 1.0)]
    pick = choose_part_map(part, whole, pool)
    assert pick.chosen == "true", pick.scores
    assert pick.scores["true"] < pick.scores["turned"]
    assert _euclid_error(whole, pick.T, gt, np.arange(part.n_vertices)) < 0.03
    assert pick.dist.shape == (part.n_vertices,) and np.median(pick.dist) < 0.02

"""Evaluation metrics on hand-made cases with known answers."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import icosphere

from nrp_core.evaluate import GeodesicRows, evaluate_map, overlap_scores, princeton_curve
from nrp_core.mesh import make_shape


def _sphere(subdiv=3):
    V, F = icosphere(subdiv)
    return make_shape(V, F, "sphere")


def test_geodesic_rows_match_great_circle_distance():
    s = _sphere(4)
    src = np.arange(0, s.n_vertices, 97)
    D = GeodesicRows(s).rows(src)
    true = np.arccos(np.clip(s.vertices[src] @ s.vertices.T, -1, 1))
    assert np.abs(D - true).mean() < 0.02 and np.abs(D - true).max() < 0.06


@pytest.mark.slow
def test_identity_map_has_zero_error_and_full_auc():
    s = _sphere()
    ident = np.arange(s.n_original)
    r = evaluate_map(ident, ident, s)
    assert r["mean_error"] < 1e-6
    assert abs(r["princeton_auc"] - 1.0) < 0.02


@pytest.mark.slow
def test_shifted_map_has_the_known_error():
    """Rotating the sphere's map by angle a about z moves equatorial points by ~a (geodesic)."""
    s = _sphere(4)
    V = s.vertices
    a = 0.3
    R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    from scipy.spatial import cKDTree

    shifted = cKDTree(V).query(V @ R.T)[1]
    eq = np.abs(V[:, 2]) < 0.05
    gt = np.where(eq, np.arange(s.n_vertices), -1)
    r = evaluate_map(shifted, gt, s)
    expected = a / np.sqrt(4 * np.pi)  # unit sphere area 4 pi (mesh slightly less)
    assert abs(r["mean_error"] - expected) / expected < 0.12


def test_princeton_curve_monotone_and_bounded():
    rng = np.random.default_rng(0)
    e = rng.exponential(0.05, size=1000)
    radii, frac, area = princeton_curve(e)
    assert np.all(np.diff(frac) >= 0)
    assert radii[0] == 0 and abs(radii[-1] - 0.25) < 1e-12
    assert 0 <= area <= 1
    _, _, a2 = princeton_curve(e * 2)
    assert a2 < area  # larger errors, smaller area


def test_overlap_scores_on_known_masks():
    p = np.array([1, 1, 1, 0, 0, 0], bool)
    t = np.array([0, 1, 1, 1, 0, 0], bool)
    s = overlap_scores(p, t)
    assert abs(s["iou"] - 0.5) < 1e-12 and abs(s["precision"] - 2 / 3) < 1e-12 and abs(s["recall"] - 2 / 3) < 1e-12


@pytest.mark.slow
def test_symmetric_variant_forgives_the_mirror():
    s = _sphere()
    V = s.vertices
    from scipy.spatial import cKDTree

    mirror = cKDTree(V).query(V * np.array([-1, 1, 1]))[1]
    ident = np.arange(s.n_vertices)
    r = evaluate_map(mirror, ident, s, gt_sym=mirror)
    assert r["mean_error"] > 0.1
    assert r["mean_error_symmetric"] < 1e-6
    assert r["flip_fraction"] > 0.9

"""The add-on's bpy-free result palette (colors.region_colors) and time estimate (estimate.py)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import icosphere

from nrp_addon import colors, estimate


def _creature_like():
    """A stretched, bent sphere (no symmetry the palette could lean on)."""
    V, F = icosphere(4)
    V = V * np.array([2.0, 1.0, 0.7])
    V[:, 2] += 0.3 * V[:, 0] ** 2
    return V, F


def _adjacent_region_pairs(labels, F):
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    a, b = labels[e[:, 0]], labels[e[:, 1]]
    return {tuple(sorted(p)) for p in np.stack([a, b], 1)[a != b].tolist()}


def _min_neighbour_contrast(c, labels, pairs):
    means = np.stack([c[labels == r, :3].mean(0) for r in range(labels.max() + 1)])
    return min(np.linalg.norm(means[i] - means[j]) for i, j in pairs)


def test_region_palette_is_deterministic_and_in_range():
    V, F = _creature_like()
    a, b = colors.region_colors(V, F), colors.region_colors(V.copy(), F.copy())
    assert a.dtype == np.float32 and a.shape == (len(V), 4)
    assert np.array_equal(a, b)
    assert np.all(a[:, 3] == 1) and np.all((a[:, :3] >= 0) & (a[:, :3] <= 1))
    # no vertex looks like "unmatched": the palette holds no grey
    grey = colors.srgb_to_linear(np.full(3, 0.46))
    assert np.min(np.linalg.norm(a[:, :3] - grey, axis=1)) > 0.02
    assert len(np.unique(colors.region_labels(V, F)[0])) == colors.DEFAULT_REGIONS


def _to_srgb(c):
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(np.maximum(c, 0), 1 / 2.4) - 0.055)


def test_neighbouring_regions_get_clearly_different_colours():
    """The measurable "high contrast", on screen (sRGB), against the old position-to-RGB
    colouring: (1) the mean colours of neighbouring regions lie farther apart; (2) of
    two vertices 8-15% of the model's size apart (a correspondence error one should
    see), far more pairs differ clearly in colour."""
    V, F = _creature_like()
    labels = colors.region_labels(V, F)[0]
    pairs = _adjacent_region_pairs(labels, F)
    assert len(pairs) >= colors.DEFAULT_REGIONS  # a real neighbourhood graph
    new, old = _to_srgb(colors.region_colors(V, F)[:, :3]), _to_srgb(colors.coordinate_colors(V)[:, :3])
    assert _min_neighbour_contrast(new, labels, pairs) > 1.3 * _min_neighbour_contrast(old, labels, pairs)
    rng = np.random.default_rng(0)
    i, j = rng.integers(0, len(V), (2, 20_000))
    d = np.linalg.norm(V[i] - V[j], axis=1) / np.linalg.norm(V.max(0) - V.min(0))
    i, j = i[(d > 0.08) & (d < 0.15)], j[(d > 0.08) & (d < 0.15)]

    def clearly_different(c):  # a quarter of the way across the colour cube
        return float((np.linalg.norm(c[i] - c[j], axis=1) > 0.25).mean())

    assert clearly_different(new) > 2.5 * clearly_different(old)


def test_region_palette_is_smooth_inside_regions():
    V, F = _creature_like()
    labels = colors.region_labels(V, F)[0]
    c = colors.region_colors(V, F)[:, :3].astype(np.float64)
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    step = np.linalg.norm(c[e[:, 0]] - c[e[:, 1]], axis=1)
    inside = labels[e[:, 0]] == labels[e[:, 1]]
    assert np.median(step[inside]) < 0.25 * np.median(step[~inside])


def test_regions_follow_the_surface_when_triangles_are_given():
    """Two parallel slabs nearly touching: along the surface they are far apart, so no
    region spans both (straight-line regions would)."""
    V, F = icosphere(3)
    A = V * np.array([1.0, 1.0, 0.05]) + [0, 0, 0.06]
    B = V * np.array([1.0, 1.0, 0.05]) - [0, 0, 0.06]
    W, G = np.concatenate([A, B]), np.concatenate([F, F + len(V)])
    labels = colors.region_labels(W, G, regions=6)[0]
    assert not set(labels[: len(V)]) & set(labels[len(V) :])


def test_pull_colors_keeps_partner_colour_and_grey():
    V, F = _creature_like()
    ref = colors.region_colors(V, F)
    match = np.arange(len(V))[::-1].copy()
    match[::7] = -1
    got = colors.pull_colors(ref, match)
    ok = match >= 0
    assert np.array_equal(got[ok], ref[match[ok]]) and np.all(got[~ok] == colors.UNMATCHED)


# --------------------------------------------------------------------- estimate
def test_estimate_reproduces_the_measurements_and_grows():
    from nrp_core.fmaps.multires import PROXY_ABOVE_VERTICES

    assert estimate.PROXIED_ABOVE == PROXY_ABOVE_VERTICES
    for curve in ("match", "match_proxied"):
        for n, sec in estimate.MEASURED[curve].items():
            assert estimate.estimate_seconds("match", [n, n]) == pytest.approx(sec, rel=1e-6)
    for sizes in ([2_000, 5_000, 10_000, 20_000, 35_000, 50_000, 64_000], [70_000, 120_000, 500_000, 2_000_000]):
        t = [estimate.estimate_seconds("match", [n, n]) for n in sizes]
        assert all(b > a for a, b in zip(t, t[1:]))  # grows within each regime
    # two meshes matched onto one reference: two pairs
    t50 = estimate.estimate_seconds("match", [50_000, 50_000])
    assert estimate.estimate_seconds("match", [50_000, 50_000, 50_000]) == pytest.approx(2 * t50)
    assert estimate.estimate_seconds("parts", [500, 30_000, 30_000]) > estimate.estimate_seconds("parts", [500, 30_000])
    assert estimate.estimate_seconds("puzzle", [5_000] * 4) > estimate.estimate_seconds("puzzle", [5_000] * 3)
    assert estimate.estimate_seconds("transfer", [50_000, 50_000]) is None
    assert estimate.estimate_seconds("match", [50_000]) is None


def test_estimate_phrase_above_20k_only():
    assert estimate.describe("match", [20_000, 19_000]) is None
    text = estimate.describe("match", [80_000, 80_000])
    assert text.startswith("about ") and text.endswith(" for 2 meshes of 80k vertices")
    assert estimate.describe("match", [30_000, 80_000]).endswith("for 2 meshes of 30k-80k vertices")
    assert estimate.format_seconds(42) == "about 40 s" and estimate.format_seconds(185) == "about 3 min"


def test_status_phrase_of_a_method_and_its_vertex_counts():
    assert estimate.status_phrase("match", [60_000, 60_000]).startswith("about ")
    assert "2 meshes of 60k vertices" in estimate.status_phrase("match", [60_000, 60_000])
    assert estimate.status_phrase("match", [5_000, 5_000]) == "starting"
    assert estimate.status_phrase("transfer", None) == "starting"  # a task that is not estimated

"""Heat geodesics, exact geodesics, the shortcut edge graph, FPS and local geodesic discs."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import icosphere
from scipy.sparse.csgraph import dijkstra

from nrp_core.errors import NRPCancelled, NRPInputError
from nrp_core.geodesics import (
    HeatGeodesics,
    edge_graph,
    exact_geodesic,
    farthest_point_sampling,
    geodesic_discs,
    heat_geodesics,
    mean_edge_length,
)
from nrp_core.mesh import make_shape


def great_circle(v: np.ndarray, s: int) -> np.ndarray:
    return np.arccos(np.clip(v @ v[s], -1.0, 1.0))


def bumpy_sphere(subdiv: int = 4, amp: float = 0.15):
    v, f = icosphere(subdiv)
    th, ph = np.arctan2(v[:, 1], v[:, 0]), np.arccos(np.clip(v[:, 2], -1, 1))
    return make_shape(v * (1 + amp * np.sin(5 * th) * np.sin(4 * ph))[:, None], f, "bumpy")


@pytest.fixture(scope="module")
def unit10k(sphere10k):
    v, f = sphere10k
    return make_shape(v / np.linalg.norm(v, axis=1, keepdims=True), f, "unit10k")


@pytest.fixture(scope="module")
def unit2k(sphere2k):
    v, f = sphere2k
    return make_shape(v / np.linalg.norm(v, axis=1, keepdims=True), f, "unit2k")


@pytest.fixture(scope="module")
def bumpy2k():
    return bumpy_sphere(4)


# ------------------------------------------------------------------ heat method
def test_heat_matches_great_circles_on_unit_sphere(unit10k):
    """Norms: mean relative error over vertices > 3 edge lengths from the source <= 2 %
    (measured 0.8 %), and max absolute error <= 2 % of the diameter pi (measured 0.8 %)."""
    s = unit10k
    h = mean_edge_length(s)
    solver = heat_geodesics(s)
    for src in (0, 777, 5000):
        d = solver.distances(src)
        gt = great_circle(s.vertices, src)
        far = gt > 3 * h
        assert d[src] == 0.0
        assert np.mean(np.abs(d - gt)[far] / gt[far]) < 0.02
        assert np.max(np.abs(d - gt)) < 0.02 * np.pi


def test_heat_time_step_and_memo(unit2k):
    h = mean_edge_length(unit2k)
    assert heat_geodesics(unit2k).t == pytest.approx(h**2)
    assert heat_geodesics(unit2k) is heat_geodesics(unit2k)
    assert HeatGeodesics(unit2k, t_factor=4.0).t == pytest.approx(4 * h**2)
    with pytest.raises(NRPInputError, match="t_factor"):
        HeatGeodesics(unit2k, t_factor=-1.0)


def test_calibration_removes_the_one_ring_offset(unit10k):
    gt = great_circle(unit10k.vertices, 123)
    far = gt > 3 * mean_edge_length(unit10k)
    plain = heat_geodesics(unit10k).distances(123)
    cal = heat_geodesics(unit10k, calibrate=True).distances(123)
    err = lambda d: np.mean(np.abs(d - gt)[far] / gt[far])  # noqa: E731
    assert err(cal) < 0.75 * err(plain)
    assert cal[123] == 0.0


def test_distances_many_rows_are_single_source_fields(unit2k):
    solver = heat_geodesics(unit2k)
    src = np.array([5, 100, 2000])
    many = solver.distances_many(src)
    assert many.shape == (3, unit2k.n_vertices) and many.dtype == np.float32
    for i, s in enumerate(src):
        np.testing.assert_allclose(many[i], solver.distances(s), rtol=1e-6, atol=1e-6)
    # one multi-source solve ~ the nearest-source distance (the heat method smooths the
    # Voronoi ridges: measured mean 0.24 h, max 1.3 h apart on this mesh)
    gap = np.abs(solver.distances(src) - many.min(axis=0))
    h = mean_edge_length(unit2k)
    assert gap.mean() < 0.5 * h and gap.max() < 2.5 * h
    assert solver.distances_many(src, dtype=np.float64).dtype == np.float64


def test_heat_is_scale_covariant(bumpy2k):
    d1 = heat_geodesics(bumpy2k).distances(10)
    scaled = make_shape(bumpy2k.vertices * 3.0, bumpy2k.faces)
    np.testing.assert_allclose(heat_geodesics(scaled).distances(10), 3.0 * d1, rtol=1e-6, atol=1e-9)


@pytest.mark.slow
def test_heat_vs_exact_on_bumpy_surface(bumpy2k):
    """Heat method against igl.exact_geodesic on a curved, non-symmetric mesh: mean
    relative error < 4 % (measured 2.2 %)."""
    h = mean_edge_length(bumpy2k)
    for src in (0, 1234):
        ex = exact_geodesic(bumpy2k, src)
        d = heat_geodesics(bumpy2k).distances(src)
        far = ex > 3 * h
        assert np.mean(np.abs(d - ex)[far] / ex[far]) < 0.04


def test_disconnected_components_are_unreachable(sphere2k):
    v, f = sphere2k
    two = make_shape(np.vstack([v, v + [5.0, 0, 0]]), np.vstack([f, f + len(v)]), "two")
    d = heat_geodesics(two).distances(0)
    assert np.all(np.isfinite(d[: len(v)])) and np.all(np.isinf(d[len(v) :]))
    samples = farthest_point_sampling(two, 4, metric="geodesic")
    assert np.any(samples < len(v)) and np.any(samples >= len(v))


def test_bad_sources_raise(unit2k):
    solver = heat_geodesics(unit2k)
    for bad in ([], [-1], [unit2k.n_vertices], [0.5]):
        with pytest.raises(NRPInputError, match="Fix"):
            solver.distances(bad)


def test_point_cloud_is_refused():
    cloud = make_shape(np.random.default_rng(0).normal(size=(50, 3)), None, "cloud")
    with pytest.raises(NRPInputError, match="point cloud"):
        heat_geodesics(cloud)


# ------------------------------------------------------------------ edge graph
@pytest.mark.parametrize("shape_name", ["unit2k", "bumpy2k"])
@pytest.mark.slow
def test_shortcut_graph_is_a_tight_upper_bound(shape_name, request):
    """Graph distances never undercut the exact polyhedral geodesic; with the unfolded
    shortcuts the mean overestimate within 0.1 sqrt(area) is < 3 % (measured 1.7 %),
    without them > 6 % (measured 9.9 %)."""
    s = request.getfixturevalue(shape_name)
    r = 0.1 * s.sqrt_area
    rel = {True: [], False: []}
    for src in (0, 100, 2000):
        ex = exact_geodesic(s, src)
        sel = (ex > 0) & (ex < r)
        for sc in (True, False):
            dg = dijkstra(edge_graph(s, shortcuts=sc), indices=src)
            assert np.all(dg >= ex - 1e-9 * s.sqrt_area)
            rel[sc].append((dg - ex)[sel] / ex[sel])
    assert np.mean(np.concatenate(rel[True])) < 0.03
    assert np.mean(np.concatenate(rel[False])) > 0.06


# ------------------------------------------------------------------ FPS
@pytest.mark.parametrize("metric", ["euclidean", "geodesic"])
def test_fps_deterministic_and_covering(unit2k, metric):
    k = 40
    a, radii = farthest_point_sampling(unit2k, k, seed=7, metric=metric, return_radii=True)
    b = farthest_point_sampling(unit2k, k, seed=7, metric=metric)
    assert a.dtype == np.int64 and a.shape == (k,)
    np.testing.assert_array_equal(a, b)
    assert a[0] == 7 and np.unique(a).size == k
    assert np.all(np.diff(radii) <= 1e-12)
    # radii[j] is the covering radius of the first j + 1 samples
    v = unit2k.vertices
    for j in (0, 9, k - 1):
        if metric == "euclidean":
            dist = np.linalg.norm(v[:, None, :] - v[a[: j + 1]][None], axis=2).min(axis=1)
        else:
            dist = heat_geodesics(unit2k).distances_many(a[: j + 1], dtype=np.float64).min(axis=0)
        assert radii[j] == pytest.approx(dist.max(), rel=1e-5)
    # better coverage than random samples of the same size
    rng = np.random.default_rng(0)
    rand = rng.choice(unit2k.n_vertices, size=k, replace=False)
    rand_cover = np.linalg.norm(v[:, None, :] - v[rand][None], axis=2).min(axis=1).max()
    fps_cover = np.linalg.norm(v[:, None, :] - v[a][None], axis=2).min(axis=1).max()
    assert fps_cover < rand_cover


def test_fps_bad_arguments(unit2k):
    with pytest.raises(NRPInputError, match="Fix"):
        farthest_point_sampling(unit2k, 0)
    with pytest.raises(NRPInputError, match="Fix"):
        farthest_point_sampling(unit2k, unit2k.n_vertices + 1)
    with pytest.raises(NRPInputError, match="metric"):
        farthest_point_sampling(unit2k, 3, metric="manhattan")


# ------------------------------------------------------------------ discs
def test_discs_are_exact_radius_limited_dijkstra(bumpy2k):
    s = bumpy2k
    r = 0.1 * s.sqrt_area
    discs = geodesic_discs(s, r, block_size=64)
    g = edge_graph(s)
    for c in (0, 17, 999, s.n_vertices - 1):
        idx, dist = discs.disc(c)
        full = dijkstra(g, indices=c)
        np.testing.assert_array_equal(idx, np.flatnonzero(full <= r))
        assert np.max(np.abs(dist - full[idx])) <= r / 65535  # uint16 quantisation
        assert dist.dtype == np.float32
    # about pi * 0.01 of the surface per disc
    assert 0.02 < discs.sizes().mean() / s.n_vertices < 0.045


def test_discs_agree_with_heat_distances(unit2k):
    """Same sets up to a boundary band: every vertex with heat distance < 0.9 r is in the
    disc, nothing beyond 1.02 r heat distance is; distances within 8 % of r (measured
    max 6.9 %: heat under-, graph overestimates)."""
    s = unit2k
    r = 0.1 * s.sqrt_area
    discs = geodesic_discs(s, r)
    heat = heat_geodesics(s)
    for c in range(0, s.n_vertices, 97):
        idx, dist = discs.disc(c)
        h = heat.distances(c)
        assert np.all(np.isin(np.flatnonzero(h < 0.9 * r), idx))
        assert np.all(h[idx] <= 1.02 * r)
        assert np.max(np.abs(dist - h[idx])) < 0.08 * r


def test_disc_subsets_lookup_and_csr(unit2k):
    s = unit2k
    r = 0.1 * s.sqrt_area
    full = geodesic_discs(s, r)
    centres = np.array([2000, 3, 77, 1500])
    sub = geodesic_discs(s, r, centers=centres, quantize=False)
    for c in centres:
        i1, d1 = full.disc(c)
        i2, d2 = sub.disc(c)
        np.testing.assert_array_equal(i1, i2)
        np.testing.assert_allclose(d1, d2, atol=r / 65535)
    with pytest.raises(NRPInputError, match="centre"):
        sub.disc(4)
    # pair lookup: symmetric, inf outside, equals disc()
    idx, dist = full.disc(77)
    np.testing.assert_allclose(full.distance(77, idx), dist)
    np.testing.assert_allclose(full.distance(idx, 77), dist, atol=2 * r / 65535)
    far = int(np.argmax(np.linalg.norm(s.vertices - s.vertices[77], axis=1)))
    assert np.isinf(full.distance(77, far)[0])
    m = full.to_csr()
    assert m.shape == (s.n_vertices, s.n_vertices) and m.dtype == np.float32
    assert m.nnz == full.nnz - s.n_vertices  # centre (zero) entries are dropped
    assert abs(m - m.T).max() <= 2 * r / 65535
    assert m.has_sorted_indices
    keep = idx != 77
    np.testing.assert_array_equal(m[77].indices, idx[keep])
    np.testing.assert_allclose(m[77].data, dist[keep])
    ms = sub.to_csr()  # rows follow the given centre order
    assert ms.shape == (4, s.n_vertices)
    for row, c in enumerate(centres):
        np.testing.assert_array_equal(ms[row].indices, np.setdiff1d(full.disc(c)[0], [c]))
    # 4 bytes per pair + per-block regions and 24 bytes of index maps per centre (at 100k
    # vertices the total is 4.03 bytes per pair; on this small mesh ~5)
    assert full.nbytes < 6 * full.nnz


def test_discs_bad_input_and_cancel(unit2k):
    with pytest.raises(NRPInputError, match="radius"):
        geodesic_discs(unit2k, -1.0)
    with pytest.raises(NRPInputError, match="duplicates"):
        geodesic_discs(unit2k, 0.1, centers=[1, 1])
    with pytest.raises(NRPCancelled):
        geodesic_discs(unit2k, 0.2, block_size=16, progress=lambda f: False)


# ------------------------------------------------------------------ real data
@pytest.mark.data
@pytest.mark.slow
def test_heat_and_discs_against_exact_on_faust(data_dir):
    """FAUST_r tr_reg_000 (4,999 v), source 100: heat vs exact mean relative error < 4 %
    (measured 2.0 %); the 0.1 sqrt(area) disc is inside the exact disc (graph distances
    are upper bounds) and covers > 90 % of it (measured 96 %, mean overestimate 1.7 %)."""
    from nrp_core.mesh import load_shape

    s = load_shape(data_dir / "faust_r_5k" / "off" / "tr_reg_000.off")
    ex = exact_geodesic(s, 100)
    far = ex > 3 * mean_edge_length(s)
    hd = heat_geodesics(s).distances(100)
    assert np.mean(np.abs(hd - ex)[far] / ex[far]) < 0.04
    r = 0.1 * s.sqrt_area
    idx, dist = geodesic_discs(s, r, centers=[100]).disc(100)
    assert np.all(dist >= ex[idx] - 1e-5 * r)
    assert np.isin(np.flatnonzero(ex <= r), idx).mean() > 0.9
    sel = ex[idx] > 0
    assert np.mean((dist[sel] - ex[idx][sel]) / ex[idx][sel]) < 0.03

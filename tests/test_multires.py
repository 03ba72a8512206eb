"""Large pairs matched on decimated proxies and lifted to every vertex (nrp_core.fmaps.multires,
nrp_core.mesh.proxy)."""

import numpy as np
import pytest
from conftest import icosphere
from scipy.spatial import cKDTree

from nrp_core import datasets
from nrp_core.errors import NRPInputError
from nrp_core.evaluate import evaluate_map
from nrp_core.fmaps.multires import PROXY_ABOVE_VERTICES, lift_map, plan_pair
from nrp_core.maps import Map
from nrp_core.match import match_shapes
from nrp_core.mesh import load_shape, make_shape
from nrp_core.mesh.components import subshape
from nrp_core.mesh.decimate import mean_spacing
from nrp_core.mesh.proxy import blend_corner_points, blend_corner_values
from nrp_core.mesh.subdivide import subdivided


@pytest.fixture(scope="module")
def bumpy_sphere():
    """A 10k-vertex sphere with smooth bumps (so that decimation has features to keep)."""
    V, F = icosphere(5)
    V = V * (1.0 + 0.1 * np.sin(3 * V[:, :1]) * np.cos(2 * V[:, 1:2]))
    return make_shape(V, F, name="bumpy")


def test_blend_corner_points_weights_renormalises_and_falls_back_to_the_heaviest_corner():
    pts = np.array([[[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]] * 3)
    bary = np.array([[0.2, 0.3, 0.5]] * 3)
    ok = np.array([[True, True, True], [True, False, True], [False, False, False]])
    out, has = blend_corner_points(pts, bary, ok, far=10.0)
    assert np.allclose(out[0], [0.3, 0.5, 0])
    assert np.allclose(out[1], [0, 0.5 / 0.7, 0])  # the missing corner's weight is shared out
    assert has.tolist() == [True, True, False]
    far = blend_corner_points(pts * 100.0, bary, ok, far=1.0)[0]
    assert np.allclose(far[0], [0, 100, 0])  # images far apart: the heaviest corner, not a point between
    vals = blend_corner_values(np.array([[1.0, 2.0, 3.0]] * 3), bary, ok)
    assert np.allclose(vals, [0.2 + 0.6 + 1.5, (0.2 + 1.5) / 0.7, 0.0])


def test_pairs_at_or_below_the_threshold_are_matched_as_they_are(bumpy_sphere):
    plan = plan_pair(bumpy_sphere, bumpy_sphere, "full")
    assert not plan.proxied and plan.source is bumpy_sphere and plan.target is bumpy_sphere
    assert bumpy_sphere.n_vertices < PROXY_ABOVE_VERTICES
    forced = plan_pair(bumpy_sphere, bumpy_sphere, "full", resolution="proxy", proxy_vertices=1000)
    assert forced.proxied and abs(forced.source.n_vertices - 1000) < 50
    assert "proxies" in forced.note(bumpy_sphere, bumpy_sphere)
    with pytest.raises(NRPInputError, match="unknown resolution 'half'.*auto, proxy, full"):
        plan_pair(bumpy_sphere, bumpy_sphere, "full", resolution="half")


def test_partial_modes_bring_both_meshes_to_one_spacing(bumpy_sphere):
    """A part keeps its density relative to the whole: both proxies share one spacing."""
    part = subshape(bumpy_sphere, bumpy_sphere.vertices[:, 2] > 0.3, name="cap")
    whole = bumpy_sphere
    plan = plan_pair(part, whole, "partial", resolution="proxy", proxy_vertices=2000)
    assert abs(plan.target.n_vertices - 2000) < 100
    assert abs(mean_spacing(plan.source) / mean_spacing(plan.target) - 1) < 0.15


def test_the_identity_on_a_proxy_lifts_to_the_identity_on_the_full_mesh(bumpy_sphere):
    """Source and target are one mesh (the second rotated and translated), the proxy map takes
    each source proxy vertex to the same place on the target proxy: every full vertex must
    come back to itself."""
    rot = np.linalg.qr(np.random.default_rng(1).normal(size=(3, 3)))[0]
    moved = make_shape(bumpy_sphere.vertices @ rot.T + 5.0, bumpy_sphere.faces, name="moved")
    plan = plan_pair(bumpy_sphere, moved, "full", resolution="proxy", proxy_vertices=1500)
    n = plan.source.n_vertices
    back = (plan.target.vertices - 5.0) @ rot  # the target proxy in the source's placement
    dist, same = cKDTree(back).query(plan.source.vertices)
    assert dist.max() < 1e-5 * mean_spacing(bumpy_sphere)  # one decimation of one surface, whatever its placement
    m = Map(same, np.ones(n), "s", "t", {"mode": "full"})
    m.extras = {"surface_corners": np.stack([same] * 3, 1), "surface_bary": np.tile([1.0, 0, 0], (n, 1))}
    out = lift_map(m, plan, bumpy_sphere, moved)
    assert out.n_source == bumpy_sphere.n_original and "proxies" in out.meta["resolution"]
    assert (out.target == np.arange(bumpy_sphere.n_original)).mean() >= 0.97
    miss = np.linalg.norm(moved.vertices[out.target] - moved.vertices, axis=1)
    assert miss.max() <= 1.5 * mean_spacing(bumpy_sphere)
    c, b = out.extras["surface_corners"], out.extras["surface_bary"]
    surf = np.einsum("nc,ncd->nd", b, moved.vertices[c])
    assert np.median(np.linalg.norm(surf - moved.vertices, axis=1)) <= 0.2 * mean_spacing(bumpy_sphere)
    assert np.allclose(out.confidence, 1.0)


def test_a_target_region_lifts_to_the_full_target(bumpy_sphere):
    plan = plan_pair(bumpy_sphere, bumpy_sphere, "partial", resolution="proxy", proxy_vertices=1500)
    pt = plan.target
    n = plan.source.n_vertices
    m = Map(np.arange(n), np.ones(n), "s", "t", {"mode": "partial"})
    m.extras = {"target_region": (pt.vertices[:, 2] > 0).astype(np.uint8)}
    out = lift_map(m, plan, bumpy_sphere, bumpy_sphere)
    region = out.extras["target_region"].astype(bool)
    assert region.shape == (bumpy_sphere.n_original,)
    truth = bumpy_sphere.vertices[:, 2] > 0
    assert (region == truth).mean() >= 0.98


@pytest.mark.slow
def test_a_proxied_faust_pair_is_as_accurate_as_the_5k_pair(data_dir):
    """FAUST_r test pair 0, each mesh subdivided once (20k vertices, the original vertices first),
    matched through 12k proxies (forced): error at the original vertices within 15% of the
    original 5k pair's, and the notes say what was done."""
    pair = datasets.dataset_pairs(data_dir, "faust")[0]
    s5, t5 = load_shape(pair.source), load_shape(pair.target)
    gt = pair.ground_truth(s5.n_original)
    base = 100 * evaluate_map(match_shapes(s5, t5, "full").target, gt, t5)["mean_error"]
    big = [make_shape(*subdivided(s.vertices, s.faces, 1), name=f"{s.name}_x4") for s in (s5, t5)]
    m = match_shapes(big[0], big[1], "full", resolution="proxy")
    assert "proxies" in m.meta["resolution"] and m.meta["proxy_vertices"]["source"] < big[0].n_vertices
    assert m.n_source == big[0].n_original and (m.target >= 0).all()
    # the first n vertices of an upsampled mesh are the original ones
    img = m.target[: s5.n_vertices]
    pred = cKDTree(t5.vertices).query(big[1].vertices[big[1].original_to_internal[img]])[1]
    pred_orig = t5.internal_to_original[pred]
    src_orig = s5.values_to_original(pred_orig, fill=-1).astype(np.int64)
    err = 100 * evaluate_map(src_orig, gt, t5)["mean_error"]
    assert err <= 1.15 * base, (err, base)


@pytest.mark.parametrize("bad", [10, 1999, 2500.5, "5000", True, -3])
@pytest.mark.parametrize("mode", ["full", "auto"])
def test_a_bad_proxy_size_is_refused_before_any_work(bumpy_sphere, bad, mode):
    with pytest.raises(NRPInputError, match="proxy_vertices.*Fix"):
        match_shapes(bumpy_sphere, bumpy_sphere, mode, resolution="proxy", proxy_vertices=bad)


@pytest.mark.slow
def test_the_proxy_size_asked_for_is_the_one_matched_on(bumpy_sphere):
    """A forced match through 3000-vertex proxies: the notes name proxies of about that size
    and the map covers every full vertex, mostly itself (a rotated copy of one mesh)."""
    rot = np.linalg.qr(np.random.default_rng(2).normal(size=(3, 3)))[0]
    moved = make_shape(bumpy_sphere.vertices @ rot.T, bumpy_sphere.faces, name="moved")
    m = match_shapes(bumpy_sphere, moved, "full", resolution="proxy", proxy_vertices=3000, k=60)
    sizes = m.meta["proxy_vertices"]
    assert abs(sizes["source"] - 3000) < 150 and abs(sizes["target"] - 3000) < 150, sizes
    assert m.n_source == bumpy_sphere.n_original and (m.target >= 0).all()
    miss = np.linalg.norm(moved.vertices[m.target] - moved.vertices, axis=1)
    assert np.median(miss) <= 2.0 * mean_spacing(bumpy_sphere)

"""SHOT descriptor: definition checks, invariances, reference equality, robustness.

Meshes are small (<= 2562 vertices); the per-vertex reference runs on subsets.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import icosphere
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from nrp_core.descriptors import _shot_numba
from nrp_core.descriptors._shot_geometry import area_weighted_normals
from nrp_core.descriptors._shot_reference import reference_shot
from nrp_core.descriptors.shot import shot, shot_length, shot_local_frames
from nrp_core.errors import NRPCancelled, NRPInputError
from nrp_core.mesh import make_shape

BACKENDS = [
    "numpy",
    pytest.param("numba", marks=pytest.mark.skipif(not _shot_numba.available(), reason="numba not installed")),
]


def blob(v: np.ndarray) -> np.ndarray:
    """Map unit-sphere points onto a smooth, asymmetric bumpy ellipsoid (same surface for any sampling)."""
    u = v / np.linalg.norm(v, axis=1, keepdims=True)
    r = 1 + 0.15 * np.sin(3 * u[:, 0] + 1) * np.cos(2 * u[:, 1]) + 0.1 * np.sin(5 * u[:, 2] + 0.5 * u[:, 0])
    return u * r[:, None] * np.array([1.5, 1.0, 0.7])


@pytest.fixture(scope="module")
def blob642():
    v, f = icosphere(3)
    return blob(v @ Rotation.random(random_state=1).as_matrix().T), f


@pytest.fixture(scope="module")
def blob2562():
    v, f = icosphere(4)
    return blob(v @ Rotation.random(random_state=1).as_matrix().T), f


def _abs_radius(v, f, rel):
    area = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum()
    return rel * np.sqrt(area)


# ------------------------------------------------------------------ definition
@pytest.mark.slow
def test_length_and_unit_rows(blob2562):
    v, f = blob2562
    d, info = shot(v, f, return_info=True)
    assert shot_length() == 352 == 32 * 11 and d.shape == (len(v), 352)
    assert shot_length(16, True) == 544 and shot_length(10, False) == 176
    assert info.zero_rows.size == 0 and not info.warnings
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-12)
    assert (d >= 0).all()
    d16 = shot(v, f, n_bins=16, double_volumes=False, indices=np.arange(50))
    assert d16.shape == (50, 4 * 4 * 17)


def test_flat_patch_puts_all_mass_in_the_cos_pm1_bin():
    # jittered planar grid in an arbitrary tilted plane: every normal is parallel to
    # the LRF z axis, so cos = +-1 exactly and only the last (first) bin is used
    rng = np.random.default_rng(0)
    g = np.stack(np.meshgrid(np.arange(30.0), np.arange(30.0)), -1).reshape(-1, 2)
    g += rng.uniform(-0.2, 0.2, g.shape)
    from scipy.spatial import Delaunay

    f = Delaunay(g).simplices.astype(np.int64)
    rot = Rotation.random(random_state=4).as_matrix()
    v = np.c_[g, np.zeros(len(g))] @ rot.T + np.array([3.0, -1.0, 2.0])
    centre = np.flatnonzero((np.abs(g - 14.5) < 6).all(axis=1))  # >= R from the border
    d = shot(v, f, radius=4.0, units="absolute", indices=centre)
    frames, valid = shot_local_frames(v, f, radius=4.0, units="absolute", indices=centre)
    assert valid.all()
    normal = area_weighted_normals(v, f)[centre]
    up = np.einsum("ij,ij->i", frames[:, 2], normal)
    np.testing.assert_allclose(np.abs(up), 1.0, atol=1e-9)
    hist = d.reshape(len(centre), 32, 11)
    mass = np.where(up > 0, (hist[:, :, 10] ** 2).sum(1), (hist[:, :, 0] ** 2).sum(1))
    total = (hist**2).sum((1, 2))
    np.testing.assert_allclose(mass, total, rtol=1e-12)  # nothing outside the cos = +-1 bin
    # ... and all 8 azimuth sectors are populated (neighbours all around)
    assert (hist.sum(axis=2).reshape(len(centre), 8, 4).sum(axis=2) > 0).all()


def test_lrf_of_an_anisotropic_gaussian_blob():
    rng = np.random.default_rng(2)
    rot = Rotation.random(random_state=7).as_matrix()
    pts = rng.normal(size=(4000, 3)) * np.array([3.0, 1.5, 0.5])
    pts = np.vstack([np.zeros(3), pts]) @ rot.T + np.array([1.0, 2.0, 3.0])
    frames, valid = shot_local_frames(pts, radius=100.0, units="absolute", indices=[0])
    assert valid[0]
    x, y, z = frames[0]
    assert abs(x @ rot[:, 0]) > 0.995  # long axis
    assert abs(z @ rot[:, 2]) > 0.995  # short axis
    np.testing.assert_allclose(frames[0] @ frames[0].T, np.eye(3), atol=1e-12)
    assert np.linalg.det(frames[0]) == pytest.approx(1.0)
    # sign rule: at least as many neighbours on the positive side of x and of z
    q = pts[1:] - pts[0]
    for axis in (x, z):
        s = q @ axis
        assert (s > 0).sum() >= (s < 0).sum()


# ------------------------------------------------------- reference equality
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize(
    "kw",
    [
        dict(radius=0.15),
        dict(radius=0.12, lrf_radius=0.18, n_bins=16),
        dict(radius=0.18, lrf_radius=0.12, double_volumes=False),
    ],
)
@pytest.mark.slow
def test_vectorised_equals_per_vertex_reference(blob642, backend, kw):
    v, f = blob642
    idx = np.arange(0, len(v), 4)
    d = shot(v, f, indices=idx, backend=backend, **kw)
    r = _abs_radius(v, f, kw["radius"])
    rl = _abs_radius(v, f, kw.get("lrf_radius", kw["radius"]))
    ref = reference_shot(
        v,
        area_weighted_normals(v, f),
        r,
        indices=idx,
        lrf_radius=rl,
        n_bins=kw.get("n_bins", 10),
        double_volumes=kw.get("double_volumes", True),
    )
    assert np.abs(ref).sum() > 0
    np.testing.assert_allclose(d, ref, atol=1e-9)


def test_chunking_subsets_and_dtype_do_not_change_rows(blob642):
    v, f = blob642
    full = shot(v, f, radius=0.12, backend="numpy")
    small_chunks = shot(v, f, radius=0.12, backend="numpy", chunk_size=7)
    np.testing.assert_allclose(small_chunks, full, atol=1e-12)
    idx = np.array([5, 600, 17, 5])
    np.testing.assert_allclose(shot(v, f, radius=0.12, indices=idx, backend="numpy"), full[idx], atol=1e-12)
    mask = np.zeros(len(v), bool)
    mask[[3, 9]] = True
    np.testing.assert_allclose(shot(v, f, radius=0.12, indices=mask, backend="numpy"), full[[3, 9]], atol=1e-12)
    f32 = shot(v, f, radius=0.12, dtype=np.float32, backend="numpy")
    assert f32.dtype == np.float32
    np.testing.assert_allclose(f32, full, atol=1e-6)
    # a Shape gives the same rows as its arrays
    np.testing.assert_allclose(shot(make_shape(v, f), radius=0.12, backend="numpy"), full, atol=1e-12)


@pytest.mark.skipif(not _shot_numba.available(), reason="numba not installed")
def test_numba_and_numpy_agree_on_a_larger_mesh(blob2562):
    v, f = blob2562
    a = shot(v, f, backend="numpy")
    b = shot(v, f, backend="numba")
    np.testing.assert_allclose(a, b, atol=1e-9)


# ------------------------------------------------------------- invariances
def test_rigid_motion_and_uniform_scale_invariance(blob2562):
    v, f = blob2562
    rot = Rotation.random(random_state=3).as_matrix()
    d0 = shot(v, f)
    d1 = shot(2.7 * v @ rot.T + np.array([1.0, -2.0, 3.0]), f)
    err = np.abs(d0 - d1).max(axis=1)
    # rows agree to rounding, except the few where rounding moves a neighbour across a
    # bin border (SHOT's interpolation is discontinuous there) or decides a near-tie
    # in the LRF: measured 98.2% of rows < 1e-6 and median ~1e-15
    assert np.median(err) < 1e-10
    assert (err < 1e-6).mean() > 0.95


def test_two_samplings_of_the_same_surface_give_similar_descriptors():
    v0, f = icosphere(4)
    va = blob(v0 @ Rotation.random(random_state=1).as_matrix().T)
    vb = blob(v0 @ Rotation.random(random_state=2).as_matrix().T)  # other vertex positions
    da = shot(va, f, radius=0.1)
    db = shot(vb, f, radius=0.1)
    _, nn = cKDTree(vb).query(va)
    mu = np.vstack([da, db]).mean(axis=0)

    def corr(a, b):
        return np.einsum("ij,ij->i", a, b) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)

    same = corr(da - mu, db[nn] - mu)
    other = corr(da - mu, (db - mu)[np.random.default_rng(0).permutation(len(db))])
    # measured: nearest-vertex centred correlation median 0.86, random pairs -0.01
    assert np.median(same) > 0.7
    assert abs(np.median(other)) < 0.2
    assert np.median(np.einsum("ij,ij->i", da, db[nn])) > 0.9  # raw cosine, measured 0.95


# --------------------------------------------------- degenerate neighbourhoods
def test_isolated_vertices_and_tiny_pieces_give_zero_rows_not_nan(blob642):
    v, f = blob642
    far = np.array([[50.0, 0, 0], [60.0, 0, 0], [60.1, 0, 0], [60.0, 0.1, 0]])  # isolated point + one triangle
    vv = np.vstack([v, far])
    ff = np.vstack([f, [[len(v) + 1, len(v) + 2, len(v) + 3]]])
    d, info = shot(vv, ff, radius=0.15, return_info=True)
    assert np.isfinite(d).all()
    assert set(info.zero_rows.tolist()) == set(range(len(v), len(v) + 4))
    assert not d[len(v) :].any()
    assert len(info.warnings) == 1 and "4 of" in info.warnings[0] and "Fix:" in info.warnings[0]
    np.testing.assert_allclose(np.linalg.norm(d[: len(v)], axis=1), 1.0)


def test_open_boundary_rows_are_finite(blob642):
    v, f = blob642
    keep = v[:, 0] > 0  # cut the blob in half: an open boundary
    fk = f[keep[f].all(axis=1)]
    d, info = shot(v, fk, radius=0.15, indices=np.flatnonzero(keep), return_info=True)
    assert np.isfinite(d).all()
    norms = np.linalg.norm(d, axis=1)
    assert np.all((np.abs(norms - 1) < 1e-12) | (norms == 0))
    assert (norms == 0).sum() == info.zero_rows.size


def test_min_neighbors_zeroes_sparse_rows(blob642):
    v, f = blob642
    d, info = shot(v, f, radius=0.15, min_neighbors=10_000, return_info=True)
    assert not d.any() and info.zero_rows.size == len(v)


# ------------------------------------------------------------ point clouds
def test_point_cloud_needs_absolute_radius_and_uses_lrf_normals(blob642):
    v, _ = blob642
    with pytest.raises(NRPInputError, match="units='absolute'"):
        shot(v)
    d = shot(v, radius=0.4, units="absolute", indices=np.arange(20))
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)


# ------------------------------------------------------------------ errors
@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(radius=-1), "radius"),
        (dict(n_bins=0), "n_bins"),
        (dict(indices=[10_000]), "out of range"),
        (dict(backend="gpu"), "backend"),
        (dict(normals=np.zeros((3, 3))), "normals"),
        (dict(units="inches"), "units"),
    ],
)
def test_bad_input_raises_with_a_fix(blob642, kw, match):
    v, f = blob642
    with pytest.raises(NRPInputError, match=match) as exc:
        shot(v, f, **kw)
    assert "Fix" in str(exc.value)


def test_progress_is_reported_and_can_cancel(blob642):
    v, f = blob642
    seen = []
    shot(v, f, radius=0.12, chunk_size=100, progress=seen.append, backend="numpy")
    assert seen[-1] == 1.0 and len(seen) == 7 and seen == sorted(seen)

    def cancel(frac):
        raise NRPCancelled("stop")

    with pytest.raises(NRPCancelled):
        shot(v, f, radius=0.12, chunk_size=100, progress=cancel, backend="numpy")


@pytest.mark.parametrize("backend", BACKENDS)
def test_concurrent_calls_from_threads(blob642, backend):
    # numba's default threading layer aborts on concurrent parallel launches: guarded
    from concurrent.futures import ThreadPoolExecutor

    v, f = blob642
    ref = shot(v, f, radius=0.12, backend=backend)
    with ThreadPoolExecutor(3) as ex:
        outs = list(ex.map(lambda _: shot(v, f, radius=0.12, backend=backend, chunk_size=100), range(6)))
    for o in outs:
        np.testing.assert_allclose(o, ref, atol=1e-12)


# ------------------------------------------------------------- numba threads
NEEDS_NUMBA = pytest.mark.skipif(not _shot_numba.available(), reason="numba not installed")


@NEEDS_NUMBA
def test_threaded_equals_serial(blob2562):
    # each centre is computed by one thread from the same data: rows may not depend
    # on the number of threads (nor on how centres are split into launches)
    v, f = blob2562
    serial = shot(v, f, backend="numba", threads=1)
    np.testing.assert_array_equal(shot(v, f, backend="numba", threads=2), serial)
    np.testing.assert_array_equal(shot(v, f, backend="numba"), serial)
    np.testing.assert_array_equal(shot(v, f, backend="numba", threads=10_000, chunk_size=333), serial)  # capped
    np.testing.assert_allclose(np.linalg.norm(serial, axis=1), 1.0, atol=1e-12)


@pytest.mark.parametrize("threads", [0, -2, 1.5, True, "all"])
def test_bad_threads_raise_with_a_fix(blob642, threads):
    v, f = blob642
    with pytest.raises(NRPInputError, match="threads") as exc:
        shot(v, f, threads=threads)
    assert "Fix" in str(exc.value)


@NEEDS_NUMBA
@pytest.mark.slow
def test_kernel_atan2_matches_libm_including_signed_zeros():
    from numba import njit

    from nrp_core.descriptors._shot_numba_bins import atan2

    @njit
    def many(y, x, out):
        for i in range(y.shape[0]):
            out[i] = atan2(y[i], x[i])

    rng = np.random.default_rng(5)
    y = rng.normal(size=200_000) * 10.0 ** rng.uniform(-6, 6, 200_000)
    x = rng.normal(size=200_000) * 10.0 ** rng.uniform(-6, 6, 200_000)
    edge_y = [0.0, -0.0, 0.0, -0.0, 1.0, -1.0, 1.0, 1.0, -1.0, 3.0, 2.0]
    edge_x = [1.0, 1.0, -1.0, -1.0, 0.0, 0.0, -0.0, 1.0, -1.0, 3.0, -2.0]  # axes, diagonals
    y = np.r_[edge_y, y]
    x = np.r_[edge_x, x]
    out = np.empty_like(y)
    many(y, x, out)
    ref = np.arctan2(y, x)
    assert np.abs(out - ref).max() < 1e-15
    np.testing.assert_array_equal(np.signbit(out[: len(edge_y)]), np.signbit(ref[: len(edge_y)]))


@pytest.mark.parametrize("backend", BACKENDS)
def test_flat_patch_sign_tie_is_the_same_in_every_path(backend):
    # on a plane every neighbour has q . z ~ 1e-16: the count and the moment tie, and
    # the canonical sign (largest component of z positive) must decide, identically in
    # the reference, numpy and numba. (Rows themselves are not compared: which
    # elevation half a neighbour at z ~ 1e-16 falls in is rounding, in any SHOT code.)
    from nrp_core.descriptors._shot_reference import reference_lrf

    rng = np.random.default_rng(1)
    g = np.stack(np.meshgrid(np.arange(16.0), np.arange(16.0)), -1).reshape(-1, 2)
    g += rng.uniform(-0.2, 0.2, g.shape)
    from scipy.spatial import Delaunay

    f = Delaunay(g).simplices.astype(np.int64)
    rot = Rotation.random(random_state=9).as_matrix()
    v = np.c_[g, np.zeros(len(g))] @ rot.T
    centre = np.flatnonzero((np.abs(g - 7.5) < 3).all(axis=1))
    canon = rot[:, 2] * np.sign(rot[np.argmax(np.abs(rot[:, 2])), 2])  # the plane normal, canonical sign
    frames, _ = shot_local_frames(v, f, radius=3.5, units="absolute", indices=centre)
    np.testing.assert_allclose(frames[:, 2], np.broadcast_to(canon, frames[:, 2].shape), atol=1e-9)
    for c in centre[:5]:
        dist = np.linalg.norm(v - v[c], axis=1)
        ref_frame = reference_lrf(v[(dist <= 3.5) & (dist > 3.5e-9)], v[c], 3.5)
        np.testing.assert_allclose(ref_frame[2], canon, atol=1e-9)
    # the descriptor's frame: all mass in the cos = +1 (-1) bin when z . normal = +1 (-1)
    d = shot(v, f, radius=3.5, units="absolute", indices=centre, backend=backend).reshape(len(centre), 32, 11)
    up = area_weighted_normals(v, f)[centre] @ canon
    mass = np.where(up > 0, (d[:, :, 10] ** 2).sum(1), (d[:, :, 0] ** 2).sum(1))
    np.testing.assert_allclose(mass, 1.0, rtol=1e-12)

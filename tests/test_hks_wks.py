"""HKS, WKS and the eigenvalue descriptor: analytic values, invariances, remeshing stability."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from conftest import icosphere
from scipy.spatial import cKDTree

from nrp_core.descriptors import eigenvalue_descriptor, eigenvalue_spectrum, hks, wks
from nrp_core.descriptors.hks import hks_times
from nrp_core.descriptors.wks import wks_energies
from nrp_core.errors import NRPInputError
from nrp_core.mesh import make_shape
from nrp_core.spectral import eigenbasis


def bumpy(V: np.ndarray) -> np.ndarray:
    """Radial bumps as a smooth function of direction: the same surface for any sampling."""
    u = V / np.linalg.norm(V, axis=1, keepdims=True)
    r = (
        1.0
        + 0.25 * np.exp(-8 * np.sum((u - [0, 0, 1]) ** 2, 1))
        + 0.15 * np.exp(-6 * np.sum((u - [1, 0, 0]) ** 2, 1))
        + 0.05 * u[:, 1] * u[:, 2]
    )
    return u * r[:, None]


def rotation(seed: int = 3) -> np.ndarray:
    q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal((3, 3)))
    return q * np.sign(np.linalg.det(q))


@pytest.fixture(scope="module")
def bumpy_pair():
    """The bumpy surface (2562 v), and a rotated, translated copy scaled by 3.7."""
    V, F = icosphere(4)
    V = bumpy(V)
    W = 3.7 * V @ rotation().T + [5.0, -2.0, 1.0]
    return make_shape(V, F), make_shape(W, F)


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / np.abs(b).max())


@pytest.mark.slow
def test_hks_unit_sphere_matches_analytic(sphere10k):
    b = eigenbasis(make_shape(*sphere10k), 25, cache=False)  # l <= 4, complete eigenspaces
    t = np.array([0.05, 0.2, 1.0]) / (4 * np.pi)  # unit-area times (area 4 pi)
    h = hks(b, times=t, heat_trace=False)
    # HKS(x, t) = sum_l (2l+1)/(4 pi) exp(-l(l+1) t) on the unit sphere; times A = 4 pi.
    T = t * 4 * np.pi
    expected = sum((2 * l + 1) * np.exp(-l * (l + 1) * T) for l in range(5))
    assert np.abs(h / expected[None, :] - 1).max() < 0.02


def test_hks_heat_trace_normalisation(bumpy_pair):
    shape, _ = bumpy_pair
    b = eigenbasis(shape, 40, cache=False)
    h = hks(b, 16)
    means = (b.mass[:, None] * h).sum(0) / b.area  # area-weighted mean of each column
    np.testing.assert_allclose(means, 1.0, rtol=1e-8)
    t = hks_times(b.evals, 16)
    assert np.isclose(t[0] * b.evals.max(), 4 * np.log(10)) and np.isclose(t[-1] * b.evals[1], 4 * np.log(10))


@pytest.mark.parametrize(
    "fn",
    [
        lambda b: hks(b, 32),
        lambda b: hks(b, 32, heat_trace=False),
        lambda b: wks(b, 32),
        lambda b: wks(b, 32, rule="pyfm"),
    ],
)
def test_invariant_under_rigid_motion_and_scaling(bumpy_pair, fn):
    a, b = (eigenbasis(s, 40, cache=False) for s in bumpy_pair)
    da, db = fn(a), fn(b)
    assert da.shape == (a.evecs.shape[0], 32) and da.dtype == np.float64
    assert _rel(db, da) < 1e-6  # exact invariance up to eigensolver rounding


@pytest.mark.slow
def test_eigenvalue_descriptor_invariant_and_weyl(bumpy_pair, sphere10k):
    a, b = (eigenbasis(s, 34, cache=False) for s in bumpy_pair)
    for mode in ("vertex", "shape"):
        assert _rel(eigenvalue_descriptor(b, 30, mode=mode), eigenvalue_descriptor(a, 30, mode=mode)) < 1e-6
    assert eigenvalue_descriptor(a, 30).shape == (a.evecs.shape[0], 30)
    assert eigenvalue_descriptor(a, 30, mode="functions").shape == (a.evecs.shape[0], 30)
    # unit sphere: lam A / (4 pi) = l (l + 1) with multiplicity 2l + 1
    spec = eigenvalue_spectrum(eigenbasis(make_shape(*sphere10k), 25, cache=False), 24)
    expected = np.concatenate([np.full(2 * l + 1, l * (l + 1.0)) for l in range(1, 5)])
    np.testing.assert_allclose(spec, expected, rtol=0.02)
    # the per-vertex "functions" have spectral coefficients diag(lam~)
    f = eigenvalue_descriptor(a, 10, mode="functions")
    coef = a.evecs.T @ (a.mass[:, None] * f) / np.sqrt(a.area)
    np.testing.assert_allclose(coef[1:11], np.diag(a.evals[1:11] * a.area), atol=1e-8 * a.evals[10] * a.area)


@pytest.mark.slow
def test_stable_under_remeshing():
    """Icosphere vs UV-sphere sampling of the same bumpy surface, compared at nearest vertices."""
    V1, F1 = icosphere(4)
    uv = trimesh.creation.uv_sphere(radius=1.0, count=[48, 64])
    s1, s2 = make_shape(bumpy(V1), F1), make_shape(bumpy(np.asarray(uv.vertices)), np.asarray(uv.faces))
    b1, b2 = eigenbasis(s1, 40, cache=False), eigenbasis(s2, 40, cache=False)
    np.testing.assert_allclose(b2.evals[1:10] * b2.area, b1.evals[1:10] * b1.area, rtol=0.03)
    t = np.geomspace(4 * np.log(10) / (b1.evals[-1] * b1.area), 4 * np.log(10) / (b1.evals[1] * b1.area), 16)
    _, nn = cKDTree(s2.vertices).query(s1.vertices)
    h1, h2 = hks(b1, times=t), hks(b2, times=t)[nn]
    # errors relative to each column's range over the surface; measured: mean 0.5 %,
    # 99th percentile 4 %, max 9 % (near the UV sphere's poles, where its triangles degenerate)
    err_h = np.abs(h1 - h2) / np.ptp(h1, axis=0)
    assert err_h.mean(0).max() < 0.02 and np.percentile(err_h, 99, axis=0).max() < 0.06 and err_h.max() < 0.15
    e, sigma = wks_energies(b1.evals * b1.area, 16)
    e = e[e < np.log(b1.evals[30] * b1.area)]  # energies resolved by both meshes' 40 pairs
    w1, w2 = wks(b1, energies=e, sigma=sigma), wks(b2, energies=e, sigma=sigma)[nn]
    err_w = np.abs(w1 - w2) / np.ptp(w1, axis=0)  # measured: mean <= 2 %, max 13 %
    assert err_w.mean(0).max() < 0.04 and err_w.max() < 0.2


def test_wks_rules_and_errors(bumpy_pair):
    b = eigenbasis(bumpy_pair[0], 40, cache=False)
    ev = b.evals * b.area
    e, s = wks_energies(ev, 50, rule="aubry")
    assert (
        np.isclose(e[0], np.log(ev[1]))
        and np.isclose(e[-1], np.log(ev[-1]) / 1.02)
        and np.isclose(s, 6 * (e[1] - e[0]))
    )
    e2, s2 = wks_energies(ev, 50, rule="pyfm")
    assert np.isclose(s2, 7 * (np.log(ev[-1]) - np.log(ev[1])) / 50) and np.isclose(e2[0], np.log(ev[1]) + 2 * s2)
    w = wks(b, 50)
    assert np.all(w >= 0) and np.all(np.isfinite(w))
    with pytest.raises(NRPInputError, match="rule"):
        wks(b, 10, rule="nope")
    with pytest.raises(NRPInputError, match="times"):
        hks(b, times=[-1.0])


@pytest.mark.data
@pytest.mark.slow
def test_faust_near_isometric_pair_descriptors_agree_at_ground_truth(data_dir):
    """FAUST_r tr_reg_000 / tr_reg_001 (two poses, separate remeshings), 5k vertices.

    Measured: unit-area eigenvalues 1-20 within 5.2 %; HKS columns correlate >= 0.997
    and WKS >= 0.84 over the ground-truth pairs; the true match ranks in the closest
    0.5 % (HKS) / 1.2 % (WKS) of target vertices (median over 300 points).
    """
    from nrp_core.mesh import load_shape

    d = data_dir / "faust_r_5k"
    A, B = load_shape(d / "off" / "tr_reg_000.off"), load_shape(d / "off" / "tr_reg_001.off")
    va = np.loadtxt(d / "corres" / "tr_reg_000.vts", dtype=np.int64) - 1
    vb = np.loadtxt(d / "corres" / "tr_reg_001.vts", dtype=np.int64) - 1
    ia, ib = A.original_to_internal[va], B.original_to_internal[vb]
    ok = (ia >= 0) & (ib >= 0)
    ia, ib = ia[ok], ib[ok]
    ba, bb = eigenbasis(A, 60, cache=False), eigenbasis(B, 60, cache=False)
    np.testing.assert_allclose(ba.evals[1:21] * ba.area, bb.evals[1:21] * bb.area, rtol=0.10)
    sel = np.random.default_rng(0).choice(len(ia), 300, replace=False)
    for Da, Db, min_corr, max_rank in ((hks(ba, 16), hks(bb, 16), 0.98, 0.02), (wks(ba, 16), wks(bb, 16), 0.75, 0.04)):
        corr = [np.corrcoef(Da[ia, j], Db[ib, j])[0, 1] for j in range(Da.shape[1])]
        assert min(corr) > min_corr
        la, lb = np.log(Da), np.log(Db)
        ranks = [np.mean(np.linalg.norm(lb - la[ia[s]], axis=1) < np.linalg.norm(lb[ib[s]] - la[ia[s]])) for s in sel]
        assert np.median(ranks) < max_rank

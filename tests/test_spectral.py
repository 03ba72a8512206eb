"""Laplacian and eigenbasis: analytic spectra, orthonormality, solver agreement, cache, fallbacks."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as sla
from conftest import icosphere

from nrp_core.cache import DiskCache
from nrp_core.errors import NRPInputError
from nrp_core.mesh import make_shape
from nrp_core.spectral import eigen as eigen_mod
from nrp_core.spectral import eigenbasis, laplacian, resolve_method, solvers, stiffness_and_mass


def bumpy_torus(nu: int, nv: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A torus (R=1, r=0.4) with bumps and jittered parameters: ``nu * nv`` vertices."""
    rng = np.random.default_rng(seed)
    u = np.arange(nu) / nu * 2 * np.pi
    v = np.arange(nv) / nv * 2 * np.pi
    U, W = np.meshgrid(u, v, indexing="ij")
    U = U + rng.uniform(-0.3, 0.3, U.shape) * (2 * np.pi / nu)
    W = W + rng.uniform(-0.3, 0.3, W.shape) * (2 * np.pi / nv)
    r = 0.4 * (1 + 0.06 * np.sin(5 * U) * np.cos(3 * W))
    V = np.stack(
        [((1 + r * np.cos(W)) * np.cos(U)).ravel(), ((1 + r * np.cos(W)) * np.sin(U)).ravel(), (r * np.sin(W)).ravel()],
        1,
    )
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a, b = i * nv + j, ((i + 1) % nu) * nv + j
    c, d = ((i + 1) % nu) * nv + (j + 1) % nv, i * nv + (j + 1) % nv
    F = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return V, F.astype(np.int64)


def _m_orth_error(basis) -> float:
    G = basis.evecs.T @ (basis.mass[:, None] * basis.evecs)
    return float(np.abs(G - np.eye(basis.k)).max())


@pytest.mark.slow
def test_unit_sphere_spectrum_and_orthonormality(sphere10k):
    shape = make_shape(*sphere10k, name="sphere10k")
    b = eigenbasis(shape, 25, cache=False)
    assert b.k == 25 and b.solver == "block_shift_invert" and b.laplacian == "cotan"
    assert np.all(np.diff(b.evals) >= 0) and b.evals[0] == 0.0
    expected = np.concatenate([np.full(2 * l + 1, l * (l + 1.0)) for l in range(5)])  # l <= 4: 25 values
    assert np.all(np.abs(b.evals[1:] - expected[1:]) <= 0.02 * expected[1:])
    assert abs(b.evals[0]) < 1e-8
    assert _m_orth_error(b) < 1e-8
    S, _ = laplacian(shape)
    D = b.evecs.T @ (S @ b.evecs)  # S-diagonal with the eigenvalues on it
    assert np.abs(D - np.diag(b.evals)).max() < 1e-8 * b.evals.max()


@pytest.mark.slow
def test_block_solver_matches_plain_eigsh():
    V, F = bumpy_torus(60, 40)  # 2400 vertices: above the dense threshold
    shape = make_shape(V, F)
    S, M = laplacian(shape, "cotan")
    k = 40
    with eigen_mod._blas_threads(1):  # keeps the reference fast on a busy machine
        ref = np.sort(sla.eigsh(S, k, M=M, sigma=-0.01)[0])
    b = eigenbasis(shape, k, cache=False, method="cotan")
    assert b.solver == "block_shift_invert"
    rel = np.abs(b.evals[1:] - ref[1:]) / ref[1:]
    assert rel.max() < 1e-8
    assert abs(b.evals[0] - max(ref[0], 0.0)) < 1e-10
    assert _m_orth_error(b) < 1e-8


def test_all_solvers_agree():
    V, F = bumpy_torus(40, 25)  # 1000 vertices: small enough for the dense reference
    S, M = laplacian(make_shape(V, F), "cotan")
    m = np.asarray(M.diagonal())
    k = 30
    sigma = solvers.default_sigma(m)
    with eigen_mod._blas_threads(1):
        ev_d, X_d, _ = solvers.dense(S, m, k)
        ev_b, X_b, info = solvers.block_shift_invert(S, m, k, sigma)
        ev_a, X_a, _ = solvers.arpack_shift_invert(S, m, k, sigma)
    assert info.cycles >= 1 and info.solves > 0
    for ev, X in ((ev_b, X_b), (ev_a, X_a)):
        assert np.abs(ev[1:] - ev_d[1:]).max() / ev_d[1:].min() < 1e-8
        G = X.T @ (m[:, None] * X)
        assert np.abs(G - np.eye(k)).max() < 1e-8
        # the same invariant subspaces: projections onto the dense eigenvectors
        P = X_d[:, :k].T @ (m[:, None] * X)
        assert np.abs(np.linalg.svd(P[: k - 3, :], compute_uv=False) - 1).max() < 1e-6


def test_eigenvalues_scale_as_inverse_area(sphere2k):
    V, F = sphere2k
    b1 = eigenbasis(make_shape(V, F), 10, cache=False)
    b2 = eigenbasis(make_shape(3.0 * V, F), 10, cache=False)
    np.testing.assert_allclose(b2.evals[1:] * 9.0, b1.evals[1:], rtol=1e-8)
    np.testing.assert_allclose(b2.area, 9.0 * b1.area, rtol=1e-12)


@pytest.mark.slow
def test_disk_cache_hit_corrupt_and_keys(sphere2k, tmp_path, monkeypatch):
    V, F = sphere2k
    cache = DiskCache(tmp_path / "c")
    calls = []
    real = eigen_mod.solve_eigenpairs

    def counting(*a, **kw):
        calls.append(1)
        return real(*a, **kw)

    monkeypatch.setattr(eigen_mod, "solve_eigenpairs", counting)
    b1 = eigenbasis(make_shape(V, F), 12, cache=cache)
    assert not b1.cache_hit and len(calls) == 1
    b2 = eigenbasis(make_shape(V, F), 12, cache=cache)  # a new Shape: no memo, disk hit
    assert b2.cache_hit and len(calls) == 1
    np.testing.assert_array_equal(b1.evecs, b2.evecs)
    shape = make_shape(V, F)
    assert eigenbasis(shape, 12, cache=cache) is eigenbasis(shape, 12, cache=cache)  # memo
    assert eigenbasis(shape, 8, cache=cache).k == 8 and len(calls) == 1  # truncated from the memo
    files = list((tmp_path / "c" / "eigenbasis").glob("*.npz"))
    assert len(files) == 1
    files[0].write_bytes(b"not a zip file at all")
    b3 = eigenbasis(make_shape(V, F), 12, cache=cache)
    assert not b3.cache_hit and len(calls) == 2
    np.testing.assert_allclose(b3.evals, b1.evals, rtol=1e-10, atol=1e-12)
    eigenbasis(make_shape(V, F), 13, cache=cache)  # another k: another key
    eigenbasis(make_shape(V, F), 12, cache=cache, method="intrinsic_delaunay")  # another Laplacian
    assert len(list((tmp_path / "c" / "eigenbasis").glob("*.npz"))) == 3 and len(calls) == 4
    eigenbasis(make_shape(V, F), 12, cache=DiskCache(enabled=False))
    assert len(calls) == 5


def test_default_cache_dir_from_env(sphere2k, tmp_path, monkeypatch):
    monkeypatch.setenv("NRP_CACHE_DIR", str(tmp_path / "env"))
    V, F = sphere2k
    eigenbasis(make_shape(V, F), 6)
    assert len(list((tmp_path / "env" / "eigenbasis").glob("*.npz"))) == 1
    assert eigenbasis(make_shape(V, F), 6).cache_hit


def test_k_too_large_and_bad_k():
    V, F = icosphere(1)  # 42 vertices
    shape = make_shape(V, F)
    b = eigenbasis(shape, 100, cache=False)
    assert b.k == 42 and b.k_requested == 100 and b.solver == "dense"
    assert _m_orth_error(b) < 1e-8
    assert b.evals[0] == 0.0 and np.all(b.evals >= 0)
    for bad in (0, -3, 2.5, True):
        with pytest.raises(NRPInputError, match="k must be"):
            eigenbasis(shape, bad, cache=False)


def test_tiny_mesh_single_triangle():
    shape = make_shape(np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]), np.array([[0, 1, 2]]))
    b = eigenbasis(shape, 5, cache=False)
    assert b.k == 3 and b.evals[0] == 0.0 and _m_orth_error(b) < 1e-8


def test_k_too_large_for_iterative_on_big_mesh():
    V, F = bumpy_torus(100, 70)  # 7000 vertices: above the dense fallback limit
    with pytest.raises(NRPInputError, match="eigenpairs"):
        eigenbasis(make_shape(V, F), 3000, cache=False)


def test_non_manifold_mesh_uses_tufted_laplacian(sphere2k):
    V, F = sphere2k
    e = F[0, :2]
    V2 = np.vstack([V, [V[e].mean(0) * 1.3]])
    F2 = np.vstack([F, [[e[0], e[1], len(V)]]])  # a fin: edge e now has three faces
    shape = make_shape(V2, F2)
    assert not shape.is_manifold
    assert resolve_method(shape) == "tufted"
    b = eigenbasis(shape, 10, cache=False)
    assert b.laplacian == "tufted" and b.evals[0] == 0.0 and np.all(b.evals >= 0)
    assert _m_orth_error(b) < 1e-8
    assert 1.8 < b.evals[1] < 2.2  # still essentially the unit sphere


def test_poor_triangulation_switches_to_intrinsic_delaunay():
    # A sheared planar grid split along the long diagonals: most interior edges are
    # non-Delaunay. For a planar mesh the intrinsic Delaunay triangulation is the
    # Delaunay triangulation, i.e. the same grid split along the short diagonals.
    nx, ny = 40, 40
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    V = np.stack([(i + 0.9 * j).ravel() / nx, (0.3 * j).ravel() / ny, np.zeros(nx * ny)], 1)
    a, b = (i * ny + j)[:-1, :-1], ((i + 1) * ny + j)[:-1, :-1]
    c, d = ((i + 1) * ny + j + 1)[:-1, :-1], (i * ny + j + 1)[:-1, :-1]
    F_bad = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    F_good = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3), np.stack([b, c, d], -1).reshape(-1, 3)])
    shape = make_shape(V, F_bad)
    S_cot, _, _ = stiffness_and_mass(shape, "cotan")
    assert (sp.triu(S_cot, 1).data > 1e-9).sum() > 0.2 * shape.edges.shape[0]  # negative cotangent weights
    assert resolve_method(shape) == "intrinsic_delaunay"
    assert resolve_method(make_shape(V, F_good)) == "cotan"
    S, m, _ = stiffness_and_mass(shape)
    assert np.all(sp.triu(S, 1).data <= 1e-12)  # all weights non-negative: an M-matrix
    np.testing.assert_allclose(m.sum(), shape.area, rtol=1e-10)
    b = eigenbasis(shape, 8, cache=False)
    good = eigenbasis(make_shape(V, F_good), 8, cache=False)
    assert b.laplacian == "intrinsic_delaunay" and good.laplacian == "cotan"
    np.testing.assert_allclose(b.evals[1:], good.evals[1:], rtol=1e-8)
    bad = eigenbasis(shape, 8, cache=False, method="cotan")
    assert np.abs(bad.evals[1:] / good.evals[1:] - 1).max() > 0.03  # what the fallback avoids


def test_point_cloud_laplacian(sphere2k):
    V, _ = sphere2k
    shape = make_shape(V, None)
    b = eigenbasis(shape, 4, cache=False)
    assert b.laplacian == "point_cloud"
    np.testing.assert_allclose(b.evals[1:4], 2.0, rtol=0.05)
    with pytest.raises(NRPInputError, match="point cloud"):
        laplacian(shape, "cotan")


def test_two_components_two_zero_eigenvalues(sphere2k):
    V, F = sphere2k
    shape = make_shape(np.vstack([V, V + [3.0, 0, 0]]), np.vstack([F, F + len(V)]))
    b = eigenbasis(shape, 6, cache=False)
    assert np.all(b.evals[:2] < 1e-8) and b.evals[2] > 1.5


def test_deterministic_signs(sphere2k):
    V, F = bumpy_torus(50, 30)
    b1 = eigenbasis(make_shape(V, F), 10, cache=False)
    b2 = eigenbasis(make_shape(V, F), 10, cache=False)
    np.testing.assert_allclose(b1.evecs, b2.evecs, atol=1e-8)
    idx = np.argmax(np.abs(b1.evecs), axis=0)
    assert np.all(b1.evecs[idx, np.arange(10)] > 0)


def _torus_problem(nu: int = 60, nv: int = 40):
    S, M = laplacian(make_shape(*bumpy_torus(nu, nv)), "cotan")
    return S, np.asarray(M.diagonal())


@pytest.mark.slow
def test_cholmod_and_superlu_backends_give_the_same_eigenpairs():
    pytest.importorskip("cholespy")
    S, m = _torus_problem()  # 2400 vertices
    k, sigma = 40, solvers.default_sigma(m)
    with eigen_mod._blas_threads(1):
        ev_c, X_c, info_c = solvers.block_shift_invert(S, m, k, sigma, backend="cholmod")
        ev_s, X_s, info_s = solvers.block_shift_invert(S, m, k, sigma, backend="superlu")
        ev_a, _, info_a = solvers.block_shift_invert(S, m, k, sigma)
    assert (info_c.factorisation, info_s.factorisation, info_a.factorisation) == ("cholmod", "superlu", "cholmod")
    np.testing.assert_allclose(ev_c[1:], ev_s[1:], rtol=1e-9)
    np.testing.assert_allclose(ev_a, ev_c, rtol=0, atol=1e-12 * ev_c.max())  # deterministic
    for X in (X_c, X_s):
        assert np.abs(X.T @ (m[:, None] * X) - np.eye(k)).max() < 1e-8
    # the same invariant subspaces (up to the last few, which may split a cluster)
    P = X_s.T @ (m[:, None] * X_c)
    assert np.abs(np.linalg.svd(P[: k - 3, :], compute_uv=False) - 1).max() < 1e-6


def test_factorise_backends_solve_and_fall_back():
    S, m = _torus_problem(30, 20)
    n = S.shape[0]
    rng = np.random.default_rng(1)
    b = rng.standard_normal((n, 5))
    sigma = solvers.default_sigma(m)
    A = (S - sigma * sp.diags(m)).tocsr()
    backends = ["superlu"] + (["cholmod"] if solvers.cholmod_available() else [])
    for backend in backends:
        solve, used = solvers.factorise(S, m, sigma, backend)
        assert used == backend
        for rhs in (b, np.asfortranarray(b), b[:, 0]):
            x = solve(rhs)
            assert x.shape == rhs.shape
            assert np.abs(A @ x - rhs).max() < 1e-8 * np.abs(rhs).max()
    # A shift inside the spectrum: S - sigma M is indefinite. Cholesky must refuse it;
    # 'auto' then falls back to the LU, which still solves the (non-singular) system.
    ev = np.sort(sla.eigsh(S, 12, M=sp.diags(m), sigma=sigma)[0])
    mid = 0.5 * (ev[6] + ev[7])
    A_mid = (S - mid * sp.diags(m)).tocsr()
    solve, used = solvers.factorise(S, m, mid, "auto")
    assert used == "superlu"
    assert np.abs(A_mid @ solve(b) - b).max() < 1e-6 * np.abs(b).max()
    if solvers.cholmod_available():
        with pytest.raises(solvers.FactorisationError, match="CHOLMOD"):
            solvers.factorise(S, m, mid, "cholmod")
    with pytest.raises(ValueError, match="backend"):
        solvers.factorise(S, m, sigma, "pardiso")


def test_tall_qr_orthonormal_and_rank_deficient():
    rng = np.random.default_rng(2)
    W = rng.standard_normal((5000, 8)) @ np.diag(np.logspace(0, -4, 8))  # cond 1e4: Cholesky QR
    Q, R = solvers._tall_qr(W)
    assert np.abs(Q.T @ Q - np.eye(8)).max() < 1e-13
    assert np.abs(Q @ R - W).max() < 1e-12 and np.allclose(R, np.triu(R))
    W[:, 3] = W[:, 1] + W[:, 2]  # exactly rank deficient: the Householder fallback
    Q, R = solvers._tall_qr(W)
    assert np.abs(Q.T @ Q - np.eye(8)).max() < 1e-13
    assert np.abs(Q @ R - W).max() < 1e-12
    assert abs(R[3, 3]) < 1e-12 * abs(R[0, 0])


def test_convergence_check_schedule():
    f = solvers._blocks_to_next_check
    assert f(None, (100, 1e-3), 8, 1e-8) == 2
    assert f((100, 1e-4), (116, 1e-3), 8, 1e-8) == 2  # residual grew: no prediction
    assert f((100, 1e-2), (116, 1e-4), 8, 1e-8) == 2  # 10x per block, 4 blocks to go: 0.7 * 4
    assert f((100, 1e-2), (116, 1e-7), 8, 1e-8) == 1  # almost there
    assert f((100, 1e-2), (116, 1e-2 * 0.9), 8, 1e-8) == 4  # slow: capped


def test_block_solver_profile_phases():
    S, m = _torus_problem(40, 40)
    prof: dict = {}
    with eigen_mod._blas_threads(1):
        ev, X, info = solvers.block_shift_invert(S, m, 20, solvers.default_sigma(m), profile=prof)
    assert {"factorise", "solves", "orthogonalise", "ritz_vectors"} <= set(prof)
    assert all(v >= 0 for v in prof.values()) and info.solves > 0


@pytest.mark.slow
def test_null_space_deflation_two_components(sphere2k):
    V, F = sphere2k
    shape = make_shape(np.vstack([V, 2.0 * V + [4.0, 0, 0]]), np.vstack([F, F + len(V)]))
    S, M = laplacian(shape, "cotan")
    m = np.asarray(M.diagonal())
    d = np.sqrt(m)
    N = solvers.null_vectors(S, d, 20)
    assert N.shape == (len(m), 2)
    assert np.abs(N.T @ N - np.eye(2)).max() < 1e-12
    assert np.abs(S @ (N / d[:, None])).max() < 1e-10 * abs(S.diagonal()).max()
    with eigen_mod._blas_threads(1):
        ev, X, info = solvers.block_shift_invert(S, m, 20, solvers.default_sigma(m))
        ref = np.sort(sla.eigsh(S, 20, M=M, sigma=-0.01)[0])
    assert np.all(ev[:2] == 0.0) and ev[2] > 0.2
    np.testing.assert_allclose(ev[2:], ref[2:], rtol=1e-9)
    assert np.abs(X.T @ (m[:, None] * X) - np.eye(20)).max() < 1e-10
    # the first two are constant on each sphere (the normalised indicator functions)
    for part in (slice(0, len(V)), slice(len(V), None)):
        assert np.ptp(X[part, :2], axis=0).max() < 1e-12 * np.abs(X[:, :2]).max()
    # not a Laplacian (constants not in its null space): nothing is deflated
    assert solvers.null_vectors(S + sp.diags(m), d, 20).shape == (len(m), 0)
    assert solvers.null_vectors(S, d, 2).shape == (len(m), 0)  # as many components as pairs


@pytest.mark.slow
def test_skipped_reorthogonalisation_guard():
    """Skipping full passes on 2 of 3 blocks loses orthogonality (measured: ~100x per block);
    the drift guard must notice and return the same answer as full re-orthogonalisation."""
    S, m = _torus_problem()
    k, sigma = 40, solvers.default_sigma(m)
    with eigen_mod._blas_threads(1):
        ev1, X1, info1 = solvers.block_shift_invert(S, m, k, sigma, reorth_every=1)
        for every in (2, 3):
            ev, X, info = solvers.block_shift_invert(S, m, k, sigma, reorth_every=every)
            np.testing.assert_allclose(ev[1:], ev1[1:], rtol=1e-9)
            assert info.orthogonality < solvers.ORTH_CHECK and info.solves <= 1.2 * info1.solves
            assert np.abs(X.T @ (m[:, None] * X) - np.eye(k)).max() < 1e-10
    assert info1.orthogonality < 1e-13

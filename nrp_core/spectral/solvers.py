"""Generalised symmetric eigensolvers for ``S phi = lam M phi`` with a diagonal ``M``.

Three solvers, all returning the ``k`` smallest eigenpairs ``(evals (k,) ascending,
evecs (n, k) M-orthonormal)``:

- :func:`block_shift_invert`: the default. A block Krylov-Schur method (blocks of 8
  vectors) on the shift-inverted operator ``(S - sigma M)^{-1} M``, with full
  re-orthogonalisation, a convergence check as the basis grows (it stops as soon as
  all ``k`` pairs converge) and a final Rayleigh-Ritz with ``S``. Its speed comes from
  (a) a sparse LU of the SPD matrix ``S - sigma M`` with a symmetric minimum-degree
  ordering (``MMD_AT_PLUS_A``, no pivoting): at 100k vertices 9.6 M factor entries
  and 0.46 s instead of COLAMD's 22 M and 1.6 s (the ordering ``eigsh`` uses), and
  triangular solves about 2x cheaper; (b) solves and Gram-Schmidt on blocks of
  vectors (level-3 BLAS, one full pass per block after a local one) instead of
  ARPACK's one vector at a time; (c) one BLAS thread (see ``eigen.SOLVER_BLAS_THREADS``).
  Measured and dropped: ARPACK with the better LU alone (little gain: its
  one-vector-at-a-time orthogonalisation and solves dominate), block sizes 16-32 (more solves than
  they save), Rayleigh-Ritz with ``S`` instead of the inverse (residuals in the
  ``S`` norm stagnate at 1e-6: high frequencies are amplified).
- :func:`arpack_shift_invert`: ``scipy.sparse.linalg.eigsh`` in shift-invert mode
  with the same factorisation; the first fallback.
- :func:`dense`: LAPACK on the dense matrix, for tiny meshes and as the last fallback.

Everything works in the symmetrically scaled basis ``D = sqrt(M)``: the standard
problem ``A z = lam z`` with ``A = D^{-1} S D^{-1}`` and ``phi = D^{-1} z``, so
Euclidean orthonormality of ``z`` is M-orthonormality of ``phi``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
import scipy.sparse.linalg as sla


#: Memory cap for the Krylov basis (n x max_dim float64); beyond it the solver restarts.
MAX_BASIS_BYTES = 1_500_000_000


class FactorisationError(RuntimeError):
    """The shifted matrix could not be factorised (singular or not finite)."""


@dataclass(frozen=True)
class SolverInfo:
    """How an eigenbasis was computed (recorded with it, for reports and tests)."""

    method: str
    sigma: float
    cycles: int = 0
    solves: int = 0
    max_residual: float = 0.0


def factorise(S: sp.spmatrix, mass: np.ndarray, sigma: float):
    """Sparse LU of ``S - sigma M`` (SPD for ``sigma < 0``); returns a solve function.

    Uses a symmetric minimum-degree ordering and no pivoting (``diag_pivot_thresh=0``),
    which is stable for SPD matrices. Raises :class:`FactorisationError` on failure.
    """
    A = (S - sigma * sp.diags(mass)).tocsc()
    try:
        lu = sla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    except (RuntimeError, ValueError) as exc:
        raise FactorisationError(str(exc)) from None
    limiter = _single_thread_blas()

    def solve(b: np.ndarray) -> np.ndarray:
        if limiter is None:
            return lu.solve(b)
        with limiter.limit(limits=1, user_api="blas"):
            return lu.solve(b)

    # A zero or non-finite pivot shows up as non-finite solves; check once.
    probe = solve(np.ones(A.shape[0]))
    if not np.all(np.isfinite(probe)):
        raise FactorisationError("the factorisation produced non-finite values (singular matrix)")
    return solve


def _single_thread_blas():
    """A threadpoolctl controller, or None when threadpoolctl is not installed.

    SuperLU's triangular solves call BLAS on small supernodal blocks; a multi-threaded
    OpenBLAS spends more time waking and synchronising its threads than computing
    there (measured: 5-10x slower solves on a busy 2-core machine), so the solves run
    with one BLAS thread. Dense block operations elsewhere keep all threads.
    """
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:  # optional: without it the solves just use the default threads
        return None
    return ThreadpoolController()


def _orthonormalise_against(Q: np.ndarray, W: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Columns of ``W`` made orthonormal and orthogonal to the orthonormal ``Q`` (CGS2 + QR).

    Rank-deficient directions are replaced by random ones, so the output always has
    ``W.shape[1]`` columns.
    """
    for _ in range(2):
        if Q.shape[1]:
            W = W - Q @ (Q.T @ W)
    norms_before = np.linalg.norm(W, axis=0)
    W, R = np.linalg.qr(W)
    small = np.abs(np.diag(R)) <= 1e-10 * max(float(norms_before.max(initial=0.0)), 1e-300)
    if small.any():
        W[:, small] = rng.standard_normal((W.shape[0], int(small.sum())))
        for _ in range(2):
            if Q.shape[1]:
                W[:, small] -= Q @ (Q.T @ W[:, small])
            keep = W[:, ~small]
            W[:, small] -= keep @ (keep.T @ W[:, small])
        W[:, small], _ = np.linalg.qr(W[:, small])
    return W


def _block_gram_schmidt(Q: np.ndarray, W: np.ndarray, rng: np.random.Generator, lo: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split ``W = Q C + Qn R`` with ``Qn`` orthonormal and orthogonal to ``Q``.

    ``Q[:, lo:]`` holds the columns along which ``W`` has large components in exact
    arithmetic (the last two Lanczos blocks; after a restart, all kept Ritz vectors):
    one Gram-Schmidt pass against them, then a full pass against all of ``Q`` that
    removes the rounding components (a second full pass when a column still lost
    more than half its norm, the DGKS criterion), then QR. When ``W`` lies almost in
    ``span(Q)`` (converged directions) the normalised remainder is orthogonalised
    once more, since normalising a tiny remainder amplifies rounding. Directions with
    no remainder at all are replaced by random orthogonal ones. Each full pass reads
    ``Q`` twice, the dominant memory traffic of the solver.
    """
    C = np.zeros((Q.shape[1], W.shape[1]))
    norms0 = np.linalg.norm(W, axis=0)
    scale = float(norms0.max(initial=0.0))
    if lo > 0:
        Ql = Q[:, lo:]
        c = Ql.T @ W
        W -= Ql @ c
        C[lo:] += c
    norms = np.linalg.norm(W, axis=0)
    for it in range(3):
        c = Q.T @ W
        W -= Q @ c
        C += c
        new = np.linalg.norm(W, axis=0)
        if np.all(new > 0.5 * norms):
            break
        norms = new
    Qn, R = np.linalg.qr(W)
    if np.any(new < 1e-6 * np.maximum(norms0, 1e-300)):
        c = Q.T @ Qn
        Qn -= Q @ c
        Qn, R2 = np.linalg.qr(Qn)
        C += c @ R
        R = R2 @ R
    small = ~(np.abs(np.diag(R)) > 1e-30 * max(scale, 1e-300))
    if small.any():  # an invariant subspace was found: continue with fresh directions
        fresh = rng.standard_normal((Q.shape[0], int(small.sum())))
        Qn[:, small] = _orthonormalise_against(np.concatenate([Q, Qn[:, ~small]], axis=1), fresh, rng)
    return C, R, Qn


def block_shift_invert(
    S: sp.spmatrix,
    mass: np.ndarray,
    k: int,
    sigma: float,
    *,
    block: int | None = None,
    max_dim: int | None = None,
    tol: float = 1e-8,
    max_cycles: int = 50,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray, SolverInfo]:
    """The ``k`` smallest eigenpairs by a block Krylov-Schur method on the inverse.

    Builds an orthonormal block Krylov basis ``Q`` of ``T = (A - sigma I)^{-1}`` with
    full re-orthogonalisation, keeping the projected matrix ``H = Q^T T Q`` from the
    orthogonalisation coefficients (block Arnoldi relation ``T Q = Q H + Q_+ B``).
    Ritz pairs of ``H`` give ``lam = sigma + 1 / theta``; a pair is converged when
    its Arnoldi residual ``||B z|| <= tol * theta`` (ARPACK's criterion on the same
    operator). Unconverged: thick restart from the best ``k + block`` Ritz vectors
    (Krylov-Schur). Finally a Rayleigh-Ritz with ``A`` on the ``k`` vectors makes
    ``evecs^T S evecs = diag(evals)`` hold to rounding.

    Parameters
    ----------
    S : ``(n, n)`` sparse PSD stiffness.  mass : ``(n,)`` positive lumped masses.
    k : number of eigenpairs.  sigma : shift below the spectrum (negative).
    block : vectors per block (default 8).
    max_dim : basis size per cycle (default ``3 k + 8 block``, less when the basis would
        exceed :data:`MAX_BASIS_BYTES`; at most ``n // 2``). The basis grows block by
        block and stops as soon as all ``k`` pairs converge, usually well before this.
    tol : relative residual on the inverse operator (default 1e-8: eigenvalues then
        agree with ARPACK's to ~1e-13 relative). seed : start block seed (results are
        deterministic).

    Raises :class:`FactorisationError` when ``S - sigma M`` cannot be factorised and
    ``RuntimeError`` when it does not converge in ``max_cycles``.
    """
    n = S.shape[0]
    d = np.sqrt(mass)
    solve = factorise(S, mass, sigma)
    p = int(block or 8)
    if max_dim is None:  # big enough to converge in one cycle, within MAX_BASIS_BYTES
        max_dim = min(3 * k + 8 * p, max(2 * k + 4 * p, MAX_BASIS_BYTES // (8 * n)))
    dim = int(max_dim)
    dim = max(min(dim, n // 2 - p), k + 2 * p)
    dim = p * math.ceil(dim / p)
    if dim + p > n:
        raise RuntimeError(f"block shift-invert needs n > {dim + p} for k={k}; use the dense solver")
    rng = np.random.default_rng(seed)
    n_solves = 0

    def apply_inv(Z: np.ndarray) -> np.ndarray:  # (A - sigma I)^{-1} Z in the scaled basis
        nonlocal n_solves
        n_solves += Z.shape[1]
        return d[:, None] * solve(np.asfortranarray(d[:, None] * Z))

    Q = np.empty((n, dim + p), order="F")  # column slices Q[:, :j] stay contiguous for BLAS
    H = np.zeros((dim + p, dim))
    Q[:, :p] = _orthonormalise_against(Q[:, :0], rng.standard_normal((n, p)), rng)
    filled = p  # columns of Q in use; the last p form the block to expand next
    local_from = 0  # after a restart the first expansion couples to all kept vectors
    res = np.inf
    history: list[float] = []

    def ritz(m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Ritz pairs of the first ``m`` columns, largest theta first, with residual blocks."""
        Hs = H[:m, :m]
        theta, Z = la.eigh(0.5 * (Hs + Hs.T))
        theta, Z = theta[::-1].copy(), np.ascontiguousarray(Z[:, ::-1])  # largest theta = smallest lam
        B = H[m : m + p, m - p : m] @ Z[m - p : m, :]
        rel = np.linalg.norm(B[:, :k], axis=0) / np.maximum(np.abs(theta[:k]), 1e-300)
        return theta, Z, B, rel

    converged = False
    for cycle in range(1, max_cycles + 1):
        while filled <= dim:
            a = filled - p
            W = apply_inv(Q[:, a:filled])
            C, R, Qn = _block_gram_schmidt(Q[:, :filled], W, rng, lo=max(0, min(a - p, local_from)))
            H[:filled, a:filled] = C
            H[filled : filled + p, a:filled] = R
            Q[:, filled : filled + p] = Qn
            filled += p
            local_from = n  # from now on only the previous block couples
            m = filled - p  # columns whose image under T is known
            if m >= k + 4 * p and m < dim and (m // p) % 2 == 0:  # early exit, checked every other block
                theta, Z, B, rel = ritz(m)
                if float(rel.max()) <= tol:
                    converged = True
                    break
        if not converged:
            m = dim
            theta, Z, B, rel = ritz(m)
        res = float(rel.max())
        history.append(res)
        if res <= tol or (len(history) > 4 and res < 1e-8 and res >= 0.5 * min(history[-5:-1])):
            break  # converged, or stagnated at a level far below what eigenvalues need
        keep = p * min(math.ceil((k + p) / p), dim // p - 2)  # whole blocks, so blocks stay aligned
        Y = Q[:, :dim] @ Z[:, :keep]
        Q[:, :keep] = Y
        Q[:, keep : keep + p] = Q[:, dim : dim + p]
        H[:] = 0.0
        H[np.arange(keep), np.arange(keep)] = theta[:keep]
        H[keep : keep + p, :keep] = B[:, :keep]
        filled = keep + p
        local_from = 0
    else:
        raise RuntimeError(f"block shift-invert did not converge in {max_cycles} cycles (residual {res:.2e})")
    Y = Q[:, :m] @ Z[:, :k]
    # Final Rayleigh-Ritz with A itself on the k vectors (cheap: k x k).
    X = Y / d[:, None]
    HA = X.T @ (S @ X)
    lam, U = la.eigh(0.5 * (HA + HA.T))
    X = X @ U
    return lam, X, SolverInfo("block_shift_invert", sigma, cycle, n_solves, res)


def arpack_shift_invert(S: sp.spmatrix, mass: np.ndarray, k: int, sigma: float) -> tuple[np.ndarray, np.ndarray, SolverInfo]:
    """ARPACK ``eigsh`` in shift-invert mode on the scaled standard problem (same LU)."""
    n = S.shape[0]
    d = np.sqrt(mass)
    solve = factorise(S, mass, sigma)
    A = sp.csr_matrix(sp.diags(1.0 / d) @ S @ sp.diags(1.0 / d))
    op = sla.LinearOperator((n, n), matvec=lambda z: d * solve(d * np.ravel(z)), dtype=np.float64)
    ncv = min(n - 1, max(2 * k + 1, 20))
    evals, Z = sla.eigsh(A, k=k, sigma=sigma, OPinv=op, ncv=ncv)
    order = np.argsort(evals)
    return evals[order], Z[:, order] / d[:, None], SolverInfo("arpack_shift_invert", sigma)


def dense(S: sp.spmatrix, mass: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray, SolverInfo]:
    """LAPACK ``eigh`` on the dense scaled matrix; ``O(n^3)``, for ``n`` up to a few thousand."""
    n = S.shape[0]
    d = np.sqrt(mass)
    A = (S.toarray() / d[:, None]) / d[None, :]
    A = 0.5 * (A + A.T)
    k = min(k, n)
    evals, Z = la.eigh(A, subset_by_index=[0, k - 1])
    return evals, Z / d[:, None], SolverInfo("dense", 0.0)


def default_sigma(mass: np.ndarray) -> float:
    """A shift just below the spectrum: ``-0.01 * 4 pi / area`` (``-0.01`` on the unit sphere).

    Eigenvalues scale as ``1 / area`` (Weyl: ``lam_i ~ 4 pi i / area``), so a fixed
    absolute shift would be far too small or too large on shapes of other sizes.
    """
    return -0.01 * 4.0 * math.pi / float(np.sum(mass))

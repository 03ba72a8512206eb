"""Generalised symmetric eigensolvers for ``S phi = lam M phi`` with a diagonal ``M``.

Three solvers, all returning the ``k`` smallest eigenpairs ``(evals (k,) ascending,
evecs (n, k) M-orthonormal)``:

- :func:`block_shift_invert`: the default. A block Krylov-Schur method (blocks of 8
  vectors) on the shift-inverted operator ``(S - sigma M)^{-1} M`` with the exact null
  space (piecewise constants) deflated, re-orthogonalisation and convergence checks
  as the basis grows (it stops as soon as all ``k`` pairs converge); the converged
  Ritz pairs of the inverse are the answer. Its speed comes from (a) one sparse
  factorisation of the SPD matrix ``S - sigma M`` (:func:`factorise`): CHOLMOD's
  supernodal Cholesky when the optional ``cholespy`` package is installed
  (multi-right-hand-side solves faster than SuperLU's), else SuperLU with a
  symmetric minimum-degree ordering (``MMD_AT_PLUS_A``, no pivoting; far fewer factor
  entries than COLAMD, the ordering ``eigsh`` uses);
  (b) solves and Gram-Schmidt on blocks of vectors (level-3 BLAS, Cholesky QR) instead
  of ARPACK's one vector at a time, with a full pass against the whole basis on every
  other block only (local passes between; guarded, see ``reorth_every``); (c)
  convergence checks scheduled from the residual's decay and no Rayleigh-Ritz with
  ``S`` at the end (residuals in the ``S`` norm stagnate: high frequencies are
  amplified); (d) one BLAS thread (see ``eigen.SOLVER_BLAS_THREADS``). The shift
  stays below the spectrum so that ``S - sigma M`` is SPD and has a Cholesky factor.
  Design alternatives and their measurements are in ``CHANGELOG.md``.
- :func:`arpack_shift_invert`: ``scipy.sparse.linalg.eigsh`` in shift-invert mode
  with the same factorisation; the first fallback.
- :func:`dense`: LAPACK on the dense matrix, for tiny meshes and as the last fallback.

Everything works in the symmetrically scaled basis ``D = sqrt(M)``: the standard
problem ``A z = lam z`` with ``A = D^{-1} S D^{-1}`` and ``phi = D^{-1} z``, so
Euclidean orthonormality of ``z`` is M-orthonormality of ``phi``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from nrp_core.progress import tick

#: Largest accepted ``max |Y^T Y - I|`` of the Ritz vectors (scaled basis); good runs give ~1e-14.
ORTH_CHECK = 1e-10
#: Largest accepted drift (see ``_block_gram_schmidt``) before full passes on every block.
DRIFT_MAX = 1e-9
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
    factorisation: str = ""
    orthogonality: float = 0.0  # max |Y^T Y - I| of the returned (scaled) Ritz vectors


#: Factorisation backends, in the order ``"auto"`` tries them.
BACKENDS = ("cholmod", "superlu")


def cholmod_available() -> bool:
    """Whether the optional CHOLMOD backend (the ``cholespy`` package) can be imported."""
    try:
        import cholespy  # noqa: F401
    except ImportError:
        return False
    return True


def factorise(S: sp.spmatrix, mass: np.ndarray, sigma: float, backend: str = "auto"):
    """Factorise ``S - sigma M`` (SPD for ``sigma < 0``); returns ``(solve, backend used)``.

    ``solve(b)`` takes ``b`` of shape ``(n,)`` or ``(n, r)`` float64 (any memory order)
    and returns ``(S - sigma M)^{-1} b`` of the same shape.

    Backends: ``"cholmod"``: a supernodal sparse Cholesky (CHOLMOD through the optional
    ``cholespy`` package, with its own fill-reducing ordering), whose
    multi-right-hand-side solves are faster than SuperLU's (``benchmarks/bench_eigen.py``).
    ``"superlu"``: scipy's sparse LU with a symmetric minimum-degree ordering and no
    pivoting (``diag_pivot_thresh=0``, stable for SPD matrices). ``"auto"``: CHOLMOD
    when importable and the matrix is numerically positive definite, else SuperLU.
    Raises :class:`FactorisationError` when no backend produces a finite solve.
    """
    if backend not in ("auto",) + BACKENDS:
        raise ValueError(f"unknown factorisation backend {backend!r}; expected 'auto' or one of {BACKENDS}")
    A = (S - sigma * sp.diags(mass)).tocsc()
    errors = []
    if backend in ("auto", "cholmod") and (backend == "cholmod" or cholmod_available()):
        try:
            solve = _factorise_cholmod(A)
            _check_finite(solve, A.shape[0])
            return solve, "cholmod"
        except (ImportError, ValueError, RuntimeError, FactorisationError) as exc:
            if backend == "cholmod":
                raise FactorisationError(f"CHOLMOD: {exc}") from None
            errors.append(f"CHOLMOD: {exc}")
    try:
        solve = _factorise_superlu(A)
        _check_finite(solve, A.shape[0])
    except (RuntimeError, ValueError, FactorisationError) as exc:
        raise FactorisationError("; ".join(errors + [f"SuperLU: {exc}"])) from None
    return solve, "superlu"


def _check_finite(solve, n: int) -> None:
    """A zero or non-finite pivot shows up as non-finite solves; check once."""
    probe = solve(np.ones(n))
    if not np.all(np.isfinite(probe)):
        raise FactorisationError("the factorisation produced non-finite values (singular matrix)")


def _factorise_cholmod(A: sp.csc_matrix):
    """CHOLMOD Cholesky of the SPD ``A`` (``cholespy``); raises ``ValueError`` if not positive definite.

    ``cholespy`` takes C-contiguous ``(n, r)`` float64 right-hand sides and bundles its
    own single-threaded BLAS, so no thread limit is needed around its solves.
    """
    import cholespy

    n = A.shape[0]
    if not np.all(np.isfinite(A.data)):
        raise ValueError("the shifted matrix has non-finite entries")
    A = A.tocsc()
    A.sort_indices()
    factor = cholespy.CholeskySolverD(
        n,
        A.indptr.astype(np.int32),
        A.indices.astype(np.int32),
        np.ascontiguousarray(A.data, dtype=np.float64),
        cholespy.MatrixType.CSC,
    )

    def solve(b: np.ndarray) -> np.ndarray:
        b = np.ascontiguousarray(b, dtype=np.float64)
        x = np.empty_like(b)
        factor.solve(b, x)
        return x

    return solve


def _factorise_superlu(A: sp.csc_matrix):
    """SuperLU of ``A`` with ``MMD_AT_PLUS_A`` and no pivoting; solves with one BLAS thread."""
    lu = sla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    limiter = _single_thread_blas()

    def solve(b: np.ndarray) -> np.ndarray:
        b = np.asfortranarray(b, dtype=np.float64)
        if limiter is None:
            return lu.solve(b)
        with limiter.limit(limits=1, user_api="blas"):
            return lu.solve(b)

    return solve


class _PhaseClock:
    """Adds wall seconds per named phase into ``profile`` (a dict, or None to do nothing)."""

    def __init__(self, profile: dict | None):
        self.profile = profile
        self.t = time.perf_counter()

    def tick(self, phase: str) -> None:
        if self.profile is None:
            return
        now = time.perf_counter()
        self.profile[phase] = self.profile.get(phase, 0.0) + now - self.t
        self.t = now


def _single_thread_blas():
    """A threadpoolctl controller, or None when threadpoolctl is not installed.

    SuperLU's triangular solves call BLAS on small supernodal blocks; a multi-threaded
    OpenBLAS spends more time waking and synchronising its threads than computing
    there, so the solves run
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


def _tall_qr(W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Thin QR ``W = Qn R`` of a tall ``(n, p)`` block, ``p`` small: Cholesky QR twice.

    Two passes of ``W R^{-1}`` with ``R`` from the Cholesky factor of the ``p x p``
    Gram matrix (CholQR2) are orthogonal to rounding when ``cond(W) < 1e6`` and cost
    four level-3 products, against Householder QR's level-2 sweeps over the tall block.
    Ill-conditioned or rank-deficient
    blocks, where the Cholesky factor is unreliable, use Householder QR.
    """
    R = np.eye(W.shape[1])
    Qn = W
    for _ in range(2):
        G = Qn.T @ Qn
        try:
            Rc = la.cholesky(G, lower=False)
        except la.LinAlgError:
            return np.linalg.qr(W)
        dg = np.abs(np.diag(Rc))
        if not np.all(np.isfinite(dg)) or dg.min() <= 1e-6 * dg.max():
            return np.linalg.qr(W)
        Qn = Qn @ la.solve_triangular(Rc, np.eye(W.shape[1]), lower=False)
        R = Rc @ R
    return Qn, R


def _block_gram_schmidt(
    Q: np.ndarray,
    W: np.ndarray,
    rng: np.random.Generator,
    lo: int = 0,
    full: bool = True,
    null: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Split ``W = Q C + Qn R`` with ``Qn`` orthonormal and orthogonal to ``Q``; returns ``(C, R, Qn, drift)``.

    ``Q[:, lo:]`` holds the columns along which ``W`` has large components in exact
    arithmetic (the last two Lanczos blocks; after a restart, all kept Ritz vectors):
    one Gram-Schmidt pass against them, then a full pass against all of ``Q`` that
    removes the rounding components (a second full pass when a column still lost
    more than half its norm, the DGKS criterion), then QR. When ``W`` lies almost in
    ``span(Q)`` (converged directions) the normalised remainder is orthogonalised
    once more, since normalising a tiny remainder amplifies rounding. Directions with
    no remainder at all are replaced by random orthogonal ones. Each full pass reads
    ``Q`` twice, the dominant memory traffic of the solver.

    ``full=False`` (with ``lo > 0``): two local passes only, no full pass, unless the
    local passes cancelled more than 99.9% of a column's norm. The caller alternates
    (see :func:`block_shift_invert`): the rounding-level loss of orthogonality such a
    block keeps (~1e-13 once the null space is deflated) is removed from the next
    block by its full pass. ``drift``: the largest component of the locally
    orthogonalised ``W`` along ``Q[:, :lo]`` relative to its smallest column norm, as
    the first full pass found it (0 without one). It stays at rounding level when every
    other block gets a full pass and grows by orders of magnitude per block when two in a
    row skip it, which is why the caller never skips two in a row.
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
    if not full and lo > 0:
        c = Ql.T @ W
        W -= Ql @ c
        C[lo:] += c
        new = np.linalg.norm(W, axis=0)
        if np.all(new > 1e-3 * np.maximum(norms0, 1e-300)):
            Qn, R = _tall_qr(W)
            if np.all(np.abs(np.diag(R)) > 1e-10 * max(scale, 1e-300)):
                return C, R, Qn, 0.0
        norms = new  # severe cancellation: full passes as below
    drift = 0.0
    for it in range(3):
        c = Q.T @ W
        if it == 0 and lo > 0:
            drift = float(np.abs(c[:lo]).max() / max(float(norms.min()), 1e-300))
        W -= Q @ c
        C += c
        new = np.linalg.norm(W, axis=0)
        if np.all(new > 0.5 * norms):
            break
        norms = new
    Qn, R = _tall_qr(W)
    if np.any(new < 1e-6 * np.maximum(norms0, 1e-300)):
        c = Q.T @ Qn
        Qn -= Q @ c
        Qn, R2 = _tall_qr(Qn)
        C += c @ R
        R = R2 @ R
    small = ~(np.abs(np.diag(R)) > 1e-30 * max(scale, 1e-300))
    if small.any():  # an invariant subspace was found: continue with fresh directions
        fresh = rng.standard_normal((Q.shape[0], int(small.sum())))
        against = (
            [Q, Qn[:, ~small]] if null is None else [null, Q, Qn[:, ~small]]
        )  # fresh ones avoid the deflated null space
        Qn[:, small] = _orthonormalise_against(np.concatenate(against, axis=1), fresh, rng)
    return C, R, Qn, drift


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
    backend: str = "auto",
    profile: dict | None = None,
    reorth_every: int = 2,
) -> tuple[np.ndarray, np.ndarray, SolverInfo]:
    """The ``k`` smallest eigenpairs by a block Krylov-Schur method on the inverse.

    Builds an orthonormal block Krylov basis ``Q`` of ``T = (A - sigma I)^{-1}`` with
    full re-orthogonalisation, keeping the projected matrix ``H = Q^T T Q`` from the
    orthogonalisation coefficients (block Arnoldi relation ``T Q = Q H + Q_+ B``).
    Ritz pairs of ``H`` give ``lam = sigma + 1 / theta``; a pair is converged when
    its Arnoldi residual ``||B z|| <= tol * theta`` (ARPACK's criterion on the same
    operator). Unconverged: thick restart from the best ``k + block`` Ritz vectors
    (Krylov-Schur). The answer is the Ritz pairs ``(sigma + 1 / theta, D^{-1} Q z)``:
    with these residuals ``evecs^T S evecs = diag(evals)`` holds far below
    ``1e-8 * evals.max()``, so no final Rayleigh-Ritz with ``S`` is needed.

    Parameters
    ----------
    S : ``(n, n)`` sparse PSD stiffness.  mass : ``(n,)`` positive lumped masses.
    k : number of eigenpairs.  sigma : shift below the spectrum (negative).
    block : vectors per block (default 8).
    max_dim : basis size per cycle (default ``3 k + 8 block``, less when the basis would
        exceed :data:`MAX_BASIS_BYTES`; at most ``n // 2``). The basis grows block by
        block and stops as soon as all ``k`` pairs converge, usually well before this.
    tol : relative residual on the inverse operator (default 1e-8, ARPACK's criterion on
        the same operator). seed : start block seed (results are
        deterministic). backend : the factorisation (:func:`factorise`; ``"auto"``).
    profile : a dict to receive wall seconds per phase (``factorise``, ``solves``,
        ``orthogonalise``, ``ritz_checks``, ``ritz_vectors``, ``other``), or None.
    reorth_every : a full re-orthogonalisation pass on every this many blocks (default
        2; 1 = every block); the others get two local passes. Skipping half of them
        halves the solver's main memory traffic. It is safe because the known null
        space (piecewise constants, whose huge ``theta = -1 / sigma`` would amplify
        rounding by ~1e3 per block) is deflated exactly: it is removed from every
        block and returned as the zero eigenpairs, so the loss such a block leaves is
        rounding-level and the next full pass removes it.

    Raises :class:`FactorisationError` when ``S - sigma M`` cannot be factorised and
    ``RuntimeError`` when it does not converge in ``max_cycles``.
    """
    n = S.shape[0]
    d = np.sqrt(mass)
    clock = _PhaseClock(profile)
    solve, used = factorise(S, mass, sigma, backend)
    tick(detail="eigenbasis, factorised")
    N = null_vectors(S, d, k)  # (n, nz) scaled-basis null space, deflated
    nz = N.shape[1]
    k = k - nz  # the Krylov method finds the k - nz non-null pairs
    clock.tick("factorise")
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
        W = d[:, None] * solve(d[:, None] * Z)
        if nz:
            W -= N @ (N.T @ W)
        return W

    def ritz(m: int, want: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The ``want`` Ritz pairs of the first ``m`` columns with largest theta (first), residual blocks.

        A full divide-and-conquer eigensolve (``driver="evd"``), cheaper here than MRRR on the
        wanted subset or a banded solver.
        """
        Hs = H[:m, :m]
        theta, Z = la.eigh(0.5 * (Hs + Hs.T), driver="evd")
        top = np.arange(m - 1, m - 1 - want, -1)  # largest theta (smallest lam) first
        theta, Z = theta[top], np.ascontiguousarray(Z[:, top])
        B = H[m : m + p, m - p : m] @ Z[m - p : m, :]
        rel = np.linalg.norm(B[:, :k], axis=0) / np.maximum(np.abs(theta[:k]), 1e-300)
        return theta, Z, B, rel

    reorth_every = max(1, int(reorth_every))
    # With skipped full passes, a final orthogonality check guards the result; should it
    # fail (never seen in the tests and benchmarks), the solve reruns with every pass.
    for reorth in dict.fromkeys((reorth_every, 1)):
        Q = np.empty((n, dim + p), order="F")  # column slices Q[:, :j] stay contiguous for BLAS
        H = np.zeros((dim + p, dim))
        Q[:, :p] = _orthonormalise_against(N, rng.standard_normal((n, p)), rng)
        filled = p  # columns of Q in use; the last p form the block to expand next
        local_from = 0  # after a restart the first expansion couples to all kept vectors
        res = np.inf
        history: list[float] = []
        every = reorth  # a full pass on every this many blocks

        converged = False
        keep = p * min(math.ceil((k + p) / p), dim // p - 2)  # restart size: whole blocks, so blocks stay aligned
        for cycle in range(1, max_cycles + 1):  # noqa: B007 (the count is reported after the loop)
            next_check, last_check = k + 4 * p, None  # basis size of the next early-exit check; (m, residual)
            blocks = 0
            while filled <= dim:
                a = filled - p
                clock.tick("other")
                W = apply_inv(Q[:, a:filled])
                clock.tick("solves")
                tick(detail=f"eigenbasis, {filled} vectors")
                lo = max(0, min(a - p, local_from))
                C, R, Qn, drift = _block_gram_schmidt(Q[:, :filled], W, rng, lo=lo, full=blocks % every == 0, null=N)
                blocks += 1
                if drift > DRIFT_MAX:
                    every = 1  # orthogonality is slipping: a full pass on every block from now on
                clock.tick("orthogonalise")
                H[:filled, a:filled] = C
                H[filled : filled + p, a:filled] = R
                Q[:, filled : filled + p] = Qn
                filled += p
                local_from = n  # from now on only the previous block couples
                m = filled - p  # columns whose image under T is known
                if m >= next_check and m < dim:  # early exit
                    clock.tick("other")
                    theta, Z, B, rel = ritz(m, k)
                    clock.tick("ritz_checks")
                    r = float(rel.max())
                    if r <= tol:
                        converged = True
                        break
                    next_check = m + p * _blocks_to_next_check(last_check, (m, r), p, tol)
                    last_check = (m, r)
            if not converged:
                m = dim
                theta, Z, B, rel = ritz(m, keep)
            res = float(rel.max())
            history.append(res)
            if res <= tol or (len(history) > 4 and res < 1e-8 and res >= 0.5 * min(history[-5:-1])):
                break  # converged, or stagnated at a level far below what eigenvalues need
            Y = Q[:, :dim] @ Z[:, :keep]
            Q[:, :keep] = Y
            Q[:, keep : keep + p] = Q[:, dim : dim + p]
            H[:] = 0.0
            H[np.arange(keep), np.arange(keep)] = theta[:keep]
            H[keep : keep + p, :keep] = B[:, :keep]
            filled = keep + p
            local_from = 0
        else:
            if reorth < reorth_every or reorth_every == 1:
                raise RuntimeError(f"block shift-invert did not converge in {max_cycles} cycles (residual {res:.2e})")
            continue
        clock.tick("other")
        if not np.all(theta[:k] > 0):
            raise RuntimeError("non-positive Ritz values of the inverse: the shifted matrix is not positive definite")
        # Ritz vectors and values of the inverse are the answer: with Arnoldi residuals
        # ||r|| <= tol * theta, X^T S X = diag(lam) up to r_i^T (A - sigma) r_j / (theta_i theta_j),
        # far below 1e-8 lam_max, so no Rayleigh-Ritz with S (an n x k sparse product and
        # two n x k x k products) is needed.
        Y = Q[:, :m] @ Z[:, :k]
        orth = float(np.abs(Y.T @ Y - np.eye(k)).max())  # the check that skipped passes lost nothing
        X = np.empty((n, nz + k))  # the null vectors first (eigenvalue 0), written in place: no n x k copies
        X[:, :nz] = N / d[:, None]
        np.divide(Y, d[:, None], out=X[:, nz:])
        lam = np.concatenate([np.zeros(nz), sigma + 1.0 / theta[:k]])
        clock.tick("ritz_vectors")
        if orth > ORTH_CHECK:
            continue  # rerun with a full pass on every block (after that attempt: give up, below)
        return lam, X, SolverInfo("block_shift_invert", sigma, cycle, n_solves, res, used, orth)
    raise RuntimeError(f"block shift-invert lost orthogonality ({orth:.1e}) even with full re-orthogonalisation")


def null_vectors(S: sp.spmatrix, d: np.ndarray, k: int) -> np.ndarray:
    """The exact null space of ``A = D^{-1} S D^{-1}``: ``(n, c)`` orthonormal columns.

    One column ``D 1_C / ||D 1_C||`` per connected component ``C`` of ``S``'s graph,
    when ``S`` annihilates constants (row sums zero to ``1e-10`` of its largest
    diagonal entry: every Laplacian here). ``(n, 0)`` when that fails or when there are
    ``k`` or more (or over 64) components, where the solver then just finds them.
    """
    from scipy.sparse.csgraph import connected_components

    n = S.shape[0]
    empty = np.zeros((n, 0))
    ncomp, labels = connected_components(S, directed=False)
    if ncomp >= k or ncomp > 64:
        return empty
    scale = float(np.abs(S.diagonal()).max(initial=0.0))
    if not scale > 0 or float(np.abs(S @ np.ones(n)).max()) > 1e-10 * scale:
        return empty
    N = np.zeros((n, ncomp))
    N[np.arange(n), labels] = d
    return N / np.linalg.norm(N, axis=0)


def _blocks_to_next_check(last: tuple[int, float] | None, now: tuple[int, float], p: int, tol: float) -> int:
    """Blocks to add before the next convergence check (1 to 4).

    Residuals of a Krylov method fall roughly geometrically with the basis size; from
    the last two checks ``(basis size, max residual)`` this predicts where ``tol`` is
    reached and checks a little before it (each check is an ``m x m`` eigensolve,
    cheap next to a block of solves, so it errs on the early side).
    """
    m1, r1 = now
    if last is None or not (0 < r1 < last[1]):
        return 2
    m0, r0 = last
    rate = math.log(r1 / r0) / ((m1 - m0) / p)  # log residual change per block (< 0)
    blocks = math.log(tol / r1) / rate
    return int(min(4, max(1, math.floor(0.7 * blocks))))


def arpack_shift_invert(
    S: sp.spmatrix, mass: np.ndarray, k: int, sigma: float, *, backend: str = "auto"
) -> tuple[np.ndarray, np.ndarray, SolverInfo]:
    """ARPACK ``eigsh`` in shift-invert mode on the scaled standard problem (same factorisation)."""
    n = S.shape[0]
    d = np.sqrt(mass)
    solve, used = factorise(S, mass, sigma, backend)
    A = sp.csr_matrix(sp.diags(1.0 / d) @ S @ sp.diags(1.0 / d))
    op = sla.LinearOperator((n, n), matvec=lambda z: d * solve(d * np.ravel(z)), dtype=np.float64)
    ncv = min(n - 1, max(2 * k + 1, 20))
    evals, Z = sla.eigsh(A, k=k, sigma=sigma, OPinv=op, ncv=ncv)
    order = np.argsort(evals)
    return evals[order], Z[:, order] / d[:, None], SolverInfo("arpack_shift_invert", sigma, factorisation=used)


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

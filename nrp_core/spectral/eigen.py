"""The k smallest generalised eigenpairs of the Laplace-Beltrami operator, cached.

``S phi_i = lam_i M phi_i`` with ``S``, ``M`` from :func:`nrp_core.spectral.laplacian`.
Eigenvalues are in 1 / model units squared and scale as ``1 / area`` under a uniform
scaling of the shape; eigenvectors are M-orthonormal (``phi^T M phi = I``) and so
scale as ``1 / sqrt(area)``. Descriptors that must be scale invariant use
``lam * area`` and ``phi^2 * area`` (see :mod:`nrp_core.descriptors`).

Results are memoised on ``shape._memo`` (per shape object) and cached on disk in a
:class:`nrp_core.cache.DiskCache` keyed by a SHA-256 of the vertices, faces and the
parameters, so a second process (or a second :class:`Shape` with the same geometry)
loads the basis instead of recomputing it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from nrp_core.cache import DiskCache, as_disk_cache, content_key
from nrp_core.errors import NRPInputError
from nrp_core.mesh.shape import Shape
from nrp_core.progress import tick
from nrp_core.spectral import solvers
from nrp_core.spectral.laplacian import stiffness_and_mass

#: Meshes up to this many vertices are solved densely (LAPACK), exactly and quickly.
DENSE_MAX = 1200
#: Above this size a dense solve is too slow and too large (8 n^2 bytes) even as a fallback.
DENSE_FALLBACK_MAX = 6000
#: Bump when the computation changes in a way that changes cached results.
ALGORITHM_VERSION = 1


@dataclass(frozen=True, eq=False)  # arrays: compare fields explicitly, not with ==
class Eigenbasis:
    """A truncated Laplace-Beltrami eigenbasis.

    ``evals`` (k,) float64, ascending, ``>= 0`` (1 / model units squared);
    ``evecs`` (n, k) float64, M-orthonormal; ``mass`` (n,) float64 lumped vertex
    areas (model units squared). ``laplacian`` and ``solver`` name the methods used,
    ``cache_hit`` says whether it was read from the disk cache, ``k_requested`` is
    the ``k`` asked for (more than ``n`` is clamped to ``n``).
    """

    evals: np.ndarray
    evecs: np.ndarray
    mass: np.ndarray
    laplacian: str = ""
    solver: str = ""
    cache_hit: bool = False
    k_requested: int | None = None

    @property
    def k(self) -> int:
        return int(self.evals.shape[0])

    @property
    def area(self) -> float:
        """Total mass, the surface area in model units squared."""
        return float(np.sum(self.mass))

    def truncated(self, k: int) -> "Eigenbasis":
        """The first ``k`` eigenpairs (views, no copy)."""
        return Eigenbasis(self.evals[:k], self.evecs[:, :k], self.mass, self.laplacian, self.solver, self.cache_hit, k)

    def project(self, values: np.ndarray) -> np.ndarray:
        """Spectral coefficients ``phi^T M f``: ``(n,)`` or ``(n, d)`` -> ``(k,)`` or ``(k, d)``."""
        values = np.asarray(values, dtype=np.float64)
        w = self.mass if values.ndim == 1 else self.mass[:, None]
        return self.evecs.T @ (w * values)


def _fix_signs(evecs: np.ndarray) -> np.ndarray:
    """Deterministic signs: each eigenvector's entry of largest magnitude is positive."""
    idx = np.argmax(np.abs(evecs), axis=0)
    signs = np.sign(evecs[idx, np.arange(evecs.shape[1])])
    signs[signs == 0] = 1.0
    return evecs * signs


def _m_orthonormalise(evecs: np.ndarray, mass: np.ndarray) -> np.ndarray:
    """Re-orthonormalise in the M inner product when rounding left more than 1e-10."""
    G = evecs.T @ (mass[:, None] * evecs)
    if np.abs(G - np.eye(G.shape[0])).max() <= 1e-10:
        return evecs
    Lc = np.linalg.cholesky(G)
    return np.linalg.solve(Lc, evecs.T).T


def solve_eigenpairs(S: sp.spmatrix, mass: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray, str]:
    """The ``k`` smallest pairs of ``S phi = lam M phi`` with retries; ``k <= n``.

    Order of attempts: dense LAPACK for tiny problems; otherwise the block
    shift-invert solver at the default shift, then at 10x and 100x that shift (a
    factorisation that failed because ``S - sigma M`` was numerically singular gets
    a better-conditioned matrix), ARPACK shift-invert when the block solver does not
    converge, and dense LAPACK as the last resort for meshes up to
    :data:`DENSE_FALLBACK_MAX` vertices. Runs with :data:`SOLVER_BLAS_THREADS` BLAS
    threads. Returns ``(evals, evecs, solver name)``.
    """
    with _blas_threads(SOLVER_BLAS_THREADS):
        return _solve(S, mass, k)


#: BLAS threads used while solving (None: leave the process setting alone). One thread:
#: on a busy machine (CI, Blender's own threads, other jobs) a multi-threaded OpenBLAS
#: spends far more time synchronising than computing in this solver's many small and
#: thin BLAS calls; measured on the shared 2-core box at 5k vertices, k=100: 17.9 s with
#: the default 2 threads vs 1.25 s with one (the plain eigsh baseline: 12.4 s vs 1.55 s).
SOLVER_BLAS_THREADS: int | None = 1


class _blas_threads:
    """Context manager limiting BLAS threads via threadpoolctl (a no-op without it)."""

    def __init__(self, n: int | None):
        self.n, self._ctx = n, None

    def __enter__(self):
        if self.n is not None:
            try:
                from threadpoolctl import threadpool_limits
            except ImportError:
                return self
            self._ctx = threadpool_limits(limits=self.n, user_api="blas")
            self._ctx.__enter__()
        return self

    def __exit__(self, *exc):
        if self._ctx is not None:
            self._ctx.__exit__(*exc)
        return False


def _solve(S: sp.spmatrix, mass: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray, str]:
    n = S.shape[0]
    if n <= DENSE_MAX or 2 * k + 48 >= n // 2:
        if n > DENSE_FALLBACK_MAX:
            raise NRPInputError(
                f"k={k} eigenpairs were requested on a mesh of {n} vertices; iterative solvers need k well below "
                f"n / 4 and a dense solve of this size is too slow. Fix: ask for at most {max(1, n // 4 - 48)} "
                "eigenpairs, or subdivide the mesh."
            )
        ev, X, info = solvers.dense(S, mass, k)
        return ev, X, info.method
    sigma0 = solvers.default_sigma(mass)
    errors: list[str] = []
    for sigma in (sigma0, 10.0 * sigma0, 100.0 * sigma0):
        try:
            ev, X, info = solvers.block_shift_invert(S, mass, k, sigma)
            return ev, X, info.method
        except solvers.FactorisationError as exc:
            errors.append(f"sigma={sigma:.3g}: factorisation failed ({exc})")
            continue
        except (RuntimeError, np.linalg.LinAlgError) as exc:
            errors.append(f"sigma={sigma:.3g}: block solver: {exc}")
        try:
            ev, X, info = solvers.arpack_shift_invert(S, mass, k, sigma)
            return ev, X, info.method
        except Exception as exc:  # ArpackNoConvergence, ArpackError, factorisation errors
            errors.append(f"sigma={sigma:.3g}: ARPACK: {type(exc).__name__}: {exc}")
    if n <= DENSE_FALLBACK_MAX:
        ev, X, info = solvers.dense(S, mass, k)
        return ev, X, info.method
    raise NRPInputError(
        "the Laplace-Beltrami eigenproblem could not be solved (" + "; ".join(errors) + "). Fix: repair the mesh "
        "(remove degenerate and non-manifold parts, merge coincident vertices) or pass method='tufted'."
    )


def eigenbasis(
    shape: Shape,
    k: int = 100,
    *,
    cache: DiskCache | str | os.PathLike | bool | None = None,
    method: str = "auto",
) -> Eigenbasis:
    """The ``k`` smallest Laplace-Beltrami eigenpairs of ``shape`` (memoised and disk-cached).

    Parameters
    ----------
    shape : a validated :class:`Shape` (a point cloud uses the point-cloud Laplacian).
    k : number of eigenpairs, ``>= 1``; more than ``n`` vertices is clamped to ``n``
        (``Eigenbasis.k_requested`` keeps the request).
    cache : a :class:`DiskCache`, a directory path, ``False`` for none, or ``None``/``True``
        for the default: the enclosing :func:`nrp_core.cache.using_cache` block's cache, else
        ``$NRP_CACHE_DIR``, else the per-user cache.
    method : the Laplacian (see :mod:`nrp_core.spectral.laplacian`).

    Returns
    -------
    Eigenbasis with ``evals`` ascending and clamped at 0, ``evecs`` M-orthonormal to
    1e-10 with a deterministic sign (largest-magnitude entry positive).
    """
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise NRPInputError(f"k must be a positive whole number of eigenpairs, got {k!r}. Fix: pass e.g. k=100.")
    k = int(k)
    S, mass, lap = stiffness_and_mass(shape, method)
    tick(detail="Laplacian")
    n = S.shape[0]
    k_eff = min(k, n)
    # Memo: any basis of this Laplacian with at least k_eff pairs serves.
    for key, val in shape._memo.items():
        if key.startswith(f"eigenbasis:{lap}:") and isinstance(val, Eigenbasis) and val.k >= k_eff:
            return val.truncated(k_eff) if val.k > k_eff else val
    store = as_disk_cache(cache)
    ckey = content_key(
        "eigenbasis",
        {"vertices": shape.vertices, "faces": shape.faces},
        {"k": k_eff, "laplacian": lap, "version": ALGORITHM_VERSION},
    )

    def compute() -> dict[str, np.ndarray]:
        ev, X, solver = solve_eigenpairs(S, mass, k_eff)
        tick(detail="eigenbasis solved")
        if np.any(np.diff(ev) < 0):  # the solvers return ascending values; reorder (an n x k copy) only if not
            order = np.argsort(ev)
            ev, X = ev[order], X[:, order]
        ev = ev.copy()
        # Every Laplacian here annihilates constants, so the smallest eigenvalue is 0;
        # rounding leaves +-1e-15-sized values there and on further zero eigenvalues.
        ev[ev <= 1e-12 * max(float(ev.max(initial=0.0)), 1e-300)] = 0.0
        ev[0] = 0.0
        X = _fix_signs(_m_orthonormalise(X, mass))
        return {"evals": ev, "evecs": X, "mass": mass, "solver": np.array(solver)}

    arrays, hit = store.get_or_compute("eigenbasis", ckey, compute, ("evals", "evecs", "mass"))
    tick(detail="eigenbasis cached" if not hit else "eigenbasis read")
    evals = np.asarray(arrays["evals"], dtype=np.float64)
    evecs = np.asarray(arrays["evecs"], dtype=np.float64)
    if evals.shape != (k_eff,) or evecs.shape != (n, k_eff):  # a foreign or stale entry: recompute
        arrays = compute()
        store.store("eigenbasis", ckey, arrays)
        evals, evecs, hit = arrays["evals"], arrays["evecs"], False
    basis = Eigenbasis(evals, evecs, mass, lap, str(arrays.get("solver", "")), hit, k)
    shape._memo[f"eigenbasis:{lap}:{k_eff}"] = basis
    return basis


def as_eigenbasis(source: "Shape | Eigenbasis", k: int = 100, **kwargs) -> Eigenbasis:
    """``source`` itself when it is an :class:`Eigenbasis`, else ``eigenbasis(source, k, **kwargs)``."""
    if isinstance(source, Eigenbasis):
        return source
    if isinstance(source, Shape):
        return eigenbasis(source, k, **kwargs)
    raise NRPInputError(
        f"expected a Shape or an Eigenbasis, got {type(source).__name__}. Fix: build one with make_shape(V, F)."
    )

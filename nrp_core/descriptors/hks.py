"""Heat kernel signature (Sun, Ovsjanikov & Guibas 2009), scale invariant.

``HKS(x, t) = sum_i exp(-lam_i t) phi_i(x)^2`` over the ``k`` smallest Laplace-Beltrami
eigenpairs. Times are log-sampled on the shape's own spectrum,
``t = geomspace(4 ln 10 / lam_max, 4 ln 10 / lam_1)`` (``lam_1`` the first non-zero
eigenvalue, ``lam_max`` the largest computed one): at the longest time the term of
``phi_1`` has decayed to ``exp(-4 ln 10) = 1e-4`` of its value at ``t = 0``, at the
shortest time the highest computed frequency has.

Scale convention: under a uniform scaling ``x -> s x`` eigenvalues go as ``1 / s^2``
and ``phi^2`` as ``1 / s^2``; the times above go as ``s^2`` so ``exp(-lam t)`` is
unchanged, and the output is multiplied by the area ``A``. The values are those of
the unit-area shape: exactly invariant under rigid motion and uniform scaling (up
to eigensolver rounding). With ``heat_trace=True`` (pyFM's ``auto_HKS`` scaling) each
column is divided by the heat trace ``sum_i exp(-lam_i t)``, so its area-weighted mean
over the surface is ``1 / A * A = 1`` (``sum_x mass_x HKS(x, t) / A = 1``).
"""

from __future__ import annotations

import numpy as np

from nrp_core.errors import NRPInputError
from nrp_core.mesh.shape import Shape
from nrp_core.spectral.eigen import Eigenbasis, as_eigenbasis

#: Eigenvalues below this fraction of the largest one count as zero (one per component).
ZERO_EIGENVALUE_REL = 1e-8


def first_nonzero(evals: np.ndarray) -> float:
    """The smallest eigenvalue that is not (numerically) zero."""
    evals = np.asarray(evals, dtype=np.float64)
    nz = evals[evals > ZERO_EIGENVALUE_REL * float(evals.max(initial=0.0))]
    if nz.size == 0:
        raise NRPInputError(
            "the spectrum has no non-zero eigenvalue. Fix: compute more eigenpairs (k >= 2 per component)."
        )
    return float(nz.min())


def hks_times(evals: np.ndarray, n_times: int = 100) -> np.ndarray:
    """``(n_times,)`` log-spaced diffusion times ``[4 ln10 / lam_max, 4 ln10 / lam_1]`` (model units^2)."""
    evals = np.asarray(evals, dtype=np.float64)
    lam1, lam_max = first_nonzero(evals), float(evals.max())
    if lam_max <= lam1:
        return np.full(n_times, 4.0 * np.log(10.0) / lam1)
    return np.geomspace(4.0 * np.log(10.0) / lam_max, 4.0 * np.log(10.0) / lam1, n_times)


def hks_from_spectrum(
    evals: np.ndarray, evecs: np.ndarray, times: np.ndarray, area: float, *, heat_trace: bool = False
) -> np.ndarray:
    """``(n, len(times)) float64`` area-scaled HKS from ``evals (k,)``, ``evecs (n, k)`` M-orthonormal."""
    evals = np.asarray(evals, dtype=np.float64)
    decay = np.exp(-np.outer(evals, np.asarray(times, dtype=np.float64)))  # (k, T)
    out = (np.asarray(evecs) ** 2) @ decay * area
    if heat_trace:
        out /= decay.sum(axis=0)[None, :]
    return out


def hks(
    shape: Shape | Eigenbasis,
    n_times: int = 100,
    *,
    k: int = 100,
    heat_trace: bool = True,
    times: np.ndarray | None = None,
) -> np.ndarray:
    """Heat kernel signature, ``(n, n_times) float64``, scale invariant (see module doc).

    ``shape``: a :class:`Shape` (its memoised/cached ``eigenbasis(shape, k)`` is used)
    or an :class:`Eigenbasis`. ``times``: explicit times for the *unit-area* shape
    (then ``n_times`` is ignored); default the log-sampled rule above.
    """
    basis = as_eigenbasis(shape, k)
    if n_times < 1:
        raise NRPInputError(f"n_times must be >= 1, got {n_times}. Fix: e.g. n_times=100.")
    area = basis.area
    if times is None:
        t = hks_times(basis.evals, n_times)
    else:
        t = np.asarray(times, dtype=np.float64).ravel() * area  # unit-area times -> model units
        if t.size == 0 or not np.all(np.isfinite(t)) or np.any(t <= 0):
            raise NRPInputError("HKS times must be positive finite numbers. Fix: pass e.g. np.geomspace(1e-3, 1, 16).")
    return hks_from_spectrum(basis.evals, basis.evecs, t, area, heat_trace=heat_trace)

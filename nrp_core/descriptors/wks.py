"""Wave kernel signature (Aubry, Schlickewei & Cremers 2011), scale invariant.

``WKS(x, e) = sum_i phi_i(x)^2 g_e(lam_i) / sum_i g_e(lam_i)`` with the band-pass
``g_e(lam) = exp(-(e - log lam)^2 / (2 sigma^2))`` over log-energies ``e``.

Two published rules for the energies ``e`` and the width ``sigma`` (``rule=``):

- ``"aubry"`` (the paper's MATLAB code): ``e = linspace(log lam_1, log(lam_max) / 1.02, N)``
  with ``lam_1`` the first non-zero eigenvalue, ``sigma = wks_variance * (e[1] - e[0])``,
  ``wks_variance = 6``; zero eigenvalues are dropped.
- ``"pyfm"`` (pyFM ``auto_WKS``, also ULRSSM): ``e_min = log lam_1``, ``e_max = log lam_max``,
  ``sigma = 7 (e_max - e_min) / N``, then ``e_min += 2 sigma``, ``e_max -= 2 sigma``;
  eigenvalues below ``1e-5`` are dropped.

Scale convention: both rules are applied to the *unit-area* spectrum
``lam * A`` (the Aubry rule's ``/ 1.02`` acts on a logarithm and would otherwise depend
on the units), and ``phi^2`` is multiplied by ``A``. So the output is that of the
unit-area shape: invariant under rigid motion and uniform scaling, and two shapes
share energies when you pass the same ``energies`` (unit-area log-eigenvalue units).
"""

from __future__ import annotations

import numpy as np

from nrp_core.descriptors.hks import ZERO_EIGENVALUE_REL
from nrp_core.errors import NRPInputError
from nrp_core.mesh.shape import Shape
from nrp_core.spectral.eigen import Eigenbasis, as_eigenbasis

RULES = ("aubry", "pyfm")


def wks_energies(
    evals_unit: np.ndarray, n_energies: int = 100, *, rule: str = "aubry", wks_variance: float = 6.0
) -> tuple[np.ndarray, float]:
    """``(energies (n_energies,), sigma)`` for a unit-area spectrum ``evals_unit (k,)`` by ``rule``."""
    if rule not in RULES:
        raise NRPInputError(f"unknown WKS rule '{rule}'. Fix: use one of {', '.join(RULES)}.")
    ev = np.asarray(evals_unit, dtype=np.float64)
    floor = 1e-5 if rule == "pyfm" else ZERO_EIGENVALUE_REL * float(ev.max(initial=0.0))
    ev = ev[ev > floor]
    if ev.size < 2:
        raise NRPInputError("the WKS needs at least two non-zero eigenvalues. Fix: compute more eigenpairs (k >= 3).")
    log_e = np.log(ev)
    if rule == "aubry":
        energies = np.linspace(log_e.min(), log_e.max() / 1.02 if log_e.max() > 0 else log_e.max(), n_energies)
        step = energies[1] - energies[0] if n_energies > 1 else (log_e.max() - log_e.min())
        sigma = wks_variance * step
    else:
        e_min, e_max = float(log_e.min()), float(log_e.max())
        sigma = 7.0 * (e_max - e_min) / n_energies
        energies = np.linspace(e_min + 2 * sigma, e_max - 2 * sigma, n_energies)
    if not sigma > 0:
        raise NRPInputError("the WKS energy band is empty (all eigenvalues equal). Fix: compute more eigenpairs.")
    return energies, float(sigma)


def wks_from_spectrum(
    evals_unit: np.ndarray, evecs_unit: np.ndarray, energies: np.ndarray, sigma: float, *, floor: float = 0.0
) -> np.ndarray:
    """``(n, len(energies)) float64`` WKS from a unit-area spectrum.

    ``evals_unit (k,)`` = ``lam * A``; ``evecs_unit (n, k)`` = ``phi * sqrt(A)``;
    eigenpairs with ``evals_unit <= floor`` (the zero eigenvalue) are left out.
    """
    ev = np.asarray(evals_unit, dtype=np.float64)
    keep = ev > max(floor, 0.0)
    log_e = np.log(ev[keep])
    g = np.exp(-((np.asarray(energies)[:, None] - log_e[None, :]) ** 2) / (2.0 * sigma**2))  # (N, k')
    norm = g.sum(axis=1)
    norm[norm == 0] = 1.0
    return (np.asarray(evecs_unit)[:, keep] ** 2) @ (g / norm[:, None]).T


def wks(
    shape: Shape | Eigenbasis,
    n_energies: int = 100,
    *,
    k: int = 100,
    rule: str = "aubry",
    wks_variance: float = 6.0,
    energies: np.ndarray | None = None,
    sigma: float | None = None,
) -> np.ndarray:
    """Wave kernel signature, ``(n, n_energies) float64``, scale invariant (see module doc).

    ``shape``: a :class:`Shape` (uses ``eigenbasis(shape, k)``) or an :class:`Eigenbasis`.
    ``rule``: ``"aubry"`` or ``"pyfm"``. ``energies``/``sigma``: explicit log-energies of
    the unit-area spectrum (e.g. shared between two shapes); ``sigma`` defaults to the
    rule's width for these energies' spacing (``wks_variance * spacing``).
    """
    basis = as_eigenbasis(shape, k)
    if n_energies < 2 and energies is None:
        raise NRPInputError(f"n_energies must be >= 2, got {n_energies}. Fix: e.g. n_energies=100.")
    area = basis.area
    ev_u = basis.evals * area
    if energies is None:
        e, s = wks_energies(ev_u, n_energies, rule=rule, wks_variance=wks_variance)
    else:
        e = np.asarray(energies, dtype=np.float64).ravel()
        if e.size == 0 or not np.all(np.isfinite(e)):
            raise NRPInputError("WKS energies must be finite numbers. Fix: pass e.g. np.linspace(1, 6, 100).")
        s = sigma if sigma is not None else wks_variance * (float(np.ptp(e)) / max(e.size - 1, 1) or 1.0)
    if sigma is not None:
        s = float(sigma)
    floor = 1e-5 if rule == "pyfm" else ZERO_EIGENVALUE_REL * float(ev_u.max(initial=0.0))
    return wks_from_spectrum(ev_u, basis.evecs * np.sqrt(area), e, s, floor=floor)

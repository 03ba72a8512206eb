"""Deprecated shim: WKS with the pyFM 7-sigma rule over a given log-energy range.

The full matcher uses :func:`nrp_core.descriptors.wks.wks_from_spectrum` directly; this shim
only remains because :mod:`nrp_core.fmaps.partial` still imports it (delete it once that
import is switched). It delegates to the team's WKS, so there is one implementation.

``wks(evals (k,), evecs (n, k), n_energies, log_range) -> (n, n_energies) float64``:
log-energies spaced over ``log_range`` (default [log l_min, log l_max] of the non-zero
eigenvalues), sigma = 7 * spacing, shrunk by 2 sigma at both ends, each energy normalised
by the sum of its filter over the kept eigenvalues (those above ``1e-5 * max``).
"""

from __future__ import annotations

import numpy as np

from nrp_core.descriptors.wks import wks_from_spectrum


def wks(evals: np.ndarray, evecs: np.ndarray, n_energies: int = 100, log_range: tuple[float, float] | None = None) -> np.ndarray:
    floor = 1e-5 * max(float(np.max(evals)), 1e-12)
    log_e = np.log(evals[evals > floor])
    e_min, e_max = (float(log_e.min()), float(log_e.max())) if log_range is None else log_range
    sigma = 7.0 * (e_max - e_min) / n_energies
    energies = np.linspace(e_min + 2 * sigma, e_max - 2 * sigma, n_energies)
    return wks_from_spectrum(evals, evecs, energies, sigma, floor=floor)

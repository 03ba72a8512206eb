"""Private stand-in for WKS until :mod:`nrp_core.descriptors.wks` lands (then delete this).

``wks(evals (k,), evecs (n, k), n_energies) -> (n, n_energies) float64`` with the pyFM
auto-scale convention (field-notes 1.4): log-energies spaced over [log l_min, log l_max],
sigma = 7 * spacing, near-zero eigenvalues dropped, each energy normalised by its sum.
"""

from __future__ import annotations

import numpy as np


def wks(evals: np.ndarray, evecs: np.ndarray, n_energies: int = 100, log_range: tuple[float, float] | None = None) -> np.ndarray:
    keep = evals > 1e-5 * max(float(evals.max()), 1e-12)
    ev = evals[keep]
    phi = evecs[:, keep]
    log_e = np.log(ev)
    e_min, e_max = (log_e.min(), log_e.max()) if log_range is None else log_range
    sigma = 7.0 * (e_max - e_min) / n_energies
    e_min += 2 * sigma
    e_max -= 2 * sigma
    energies = np.linspace(e_min, e_max, n_energies)
    coefs = np.exp(-((energies[:, None] - log_e[None, :]) ** 2) / (2 * sigma**2))  # (E, k)
    out = (phi**2) @ coefs.T  # (n, E)
    return out / np.maximum(coefs.sum(axis=1), 1e-300)[None, :]

"""The slanted-diagonal prior of partial functional maps (Rodola et al., PFM).

A part's first ``r`` eigenfunctions correspond to the whole's first ``k`` (``r`` about
``k * area ratio``, both shapes on the whole's scale), so the map ``C (k_part, k_whole)``
(pull-back convention, :mod:`nrp_core.fmaps.conversions`) is large only near the slanted
diagonal ``j = i * k_whole / r``. :func:`slanted_weight` is the penalty ``W`` that grows away
from that line, :func:`estimate_rank` gives ``r``, :func:`solve_slanted` the exact descriptor fit under ``||C o W||^2``.
"""

from __future__ import annotations

import numpy as np


def estimate_rank(evals_part: np.ndarray, evals_whole: np.ndarray) -> int:
    """Number of part eigenvalues ``evals_part (k_p,)`` below the largest whole eigenvalue
    ``evals_whole (k,)`` (both on the same scale), at least 1: the part's rank ``r``."""
    return max(int(np.sum(evals_part < evals_whole.max())), 1)


def slanted_weight(k_part: int, k_whole: int, rank: float, width: float = 0.03) -> np.ndarray:
    """``(k_part, k_whole) float64`` penalty, 0 on the slanted diagonal ``j = i * k_whole / rank`` and
    growing with the distance to it (PFM's W; ``width`` is the damping of ``calcW.m``)."""
    i = np.arange(k_part)[:, None]
    j = np.arange(k_whole)[None, :]
    slope = k_whole / max(rank, 1)
    d = np.abs(j - slope * i) / np.sqrt(1 + slope**2)
    return 1.0 - np.exp(-width * d**2)


def solve_slanted(A: np.ndarray, B: np.ndarray, W: np.ndarray, w_descr: float, w_slant: float) -> np.ndarray:
    """Exact minimiser ``C (k1, k2) float64`` of ``w_descr ||C B - A||^2 + w_slant ||C o W||^2``.

    ``A (k1, d)``, ``B (k2, d)`` descriptor coefficients, ``W (k1, k2)`` the penalty of
    :func:`slanted_weight`; the problem separates by rows of ``C``: one ``k2 x k2`` solve per row."""
    k1, k2 = A.shape[0], B.shape[0]
    BBt = B @ B.T
    C = np.empty((k1, k2))
    AB = A @ B.T
    scale = np.trace(BBt) / k2 + 1e-300
    for i in range(k1):  # k1 small (<= 100) independent k2 x k2 solves
        H = w_descr * BBt + w_slant * scale * np.diag(W[i] ** 2) + 1e-9 * scale * np.eye(k2)
        C[i] = np.linalg.solve(H, w_descr * AB[i])
    return C

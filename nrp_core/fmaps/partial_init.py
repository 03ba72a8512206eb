"""SHOT-based initial functional maps for partial matching (part -> whole).

Spectral descriptors (WKS/HKS) of a part are distorted by the cut: the part's eigenfunctions
are not the whole's restricted ones, so a WKS-only C-step starts far from the right map on
cut shapes. SHOT (a local extrinsic histogram, pose invariant) only changes within one
support radius of the cut, which makes it the C-step descriptor of Rodola et al.'s PFM.
Both shapes' SHOT come from :func:`nrp_core.fmaps.shot_pairs.shot_pair` (one absolute
support radius), ``float32``.

- :func:`shot_coefficients`: the column-normalised SHOT coefficients ``A``, ``B`` of both
  shapes in their eigenbases (``C B ~ A``);
- :func:`shot_candidate`: the slanted-diagonal C-step ``min ||C B - A||^2 + ||C o W||^2`` on
  those coefficients (:mod:`nrp_core.fmaps.slanted`; pull-back convention ``C (k_part,
  k_whole)``, see :mod:`nrp_core.fmaps.conversions`).
"""

from __future__ import annotations

import numpy as np

from nrp_core.fmaps.slanted import slanted_weight, solve_slanted


def shot_coefficients(
    D_part: np.ndarray,
    D_whole: np.ndarray,
    evecs_part: np.ndarray,
    mass_part: np.ndarray,
    evecs_whole: np.ndarray,
    mass_whole: np.ndarray,
    k_part: int,
    k_whole: int,
    part_weight: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Column-normalised SHOT coefficients ``A (k_part, 352)``, ``B (k_whole, 352)`` (``C B ~ A``)."""
    w = mass_part if part_weight is None else mass_part * part_weight
    A = evecs_part[:, :k_part].T @ (w[:, None] * D_part)
    B = evecs_whole[:, :k_whole].T @ (mass_whole[:, None] * D_whole)
    nrm = np.linalg.norm(A, axis=0) + np.linalg.norm(B, axis=0) + 1e-30
    return A / nrm, B / nrm


def shot_candidate(
    D_part: np.ndarray,
    D_whole: np.ndarray,
    evecs_part: np.ndarray,
    mass_part: np.ndarray,
    evecs_whole: np.ndarray,
    mass_whole: np.ndarray,
    k_part: int,
    k_whole: int,
    rank_at_k: float,
    part_weight: np.ndarray | None = None,
    w_slant: float = 1.0,
) -> np.ndarray:
    """Slanted-diagonal C-step on SHOT: ``C (k_part, k_whole)``.

    ``evecs_* (n, >=k)`` mass-orthonormal for ``mass_* (n,)`` (both on the whole's scale);
    ``rank_at_k``: the part's rank scaled to ``k_whole`` (the slope of the diagonal);
    ``part_weight (n_part,)`` optional per-vertex weights (e.g. 0 near the cut, where SHOT
    misses half its support).
    """
    A, B = shot_coefficients(
        D_part, D_whole, evecs_part, mass_part, evecs_whole, mass_whole, k_part, k_whole, part_weight
    )
    W = slanted_weight(k_part, k_whole, rank_at_k)
    return solve_slanted(A, B, W, 1.0, w_slant)

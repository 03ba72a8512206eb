"""SHOT-based initial functional maps and a descriptor-agreement score for partial matching.

Spectral descriptors (WKS/HKS) of a part are distorted by the cut: the part's eigenfunctions
are not the whole's restricted ones, so a WKS-only C-step starts far from the right map on
cut shapes. SHOT (a local extrinsic histogram, pose invariant) only changes within one
support radius of the cut, which makes it the C-step descriptor of Rodola et al.'s PFM.

- :func:`shot_pair`: SHOT of both shapes with ONE absolute support radius
  ``radius * sqrt(whole area)`` (the part and the whole must use the same ball), ``float32``;
- :func:`shot_candidate`: the slanted-diagonal C-step ``min ||C B - A||^2 + ||C o W||^2`` on
  SHOT coefficients (pull-back convention ``C (k_part, k_whole)``, see
  :mod:`nrp_core.fmaps.conversions`);
- :func:`shot_agreement`: the median SHOT distance between part vertices and their images,
  over part vertices away from the cut: a basis-free score to rank candidate maps coming
  from different descriptors (lower is better).
"""

from __future__ import annotations

import numpy as np

from nrp_core.mesh.shape import Shape


def shot_pair(part: Shape, whole: Shape, radius: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """``(D_part (n_part, 352), D_whole (n_whole, 352))`` float32 SHOT, support ``radius * whole.sqrt_area``."""
    from nrp_core.descriptors.shot import shot

    r_abs = float(radius) * whole.sqrt_area
    return (shot(part, radius=r_abs, units="absolute", dtype=np.float32),
            shot(whole, radius=r_abs, units="absolute", dtype=np.float32))


def interior_mask(part: Shape, distance: float) -> np.ndarray:
    """``(n_part,) bool``: vertices farther than ``distance`` (model units, Euclidean) from the
    part's boundary vertices (all True on a closed part)."""
    from scipy.spatial import cKDTree

    f = part.faces
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    uniq, counts = np.unique(e, axis=0, return_counts=True)
    bverts = np.unique(uniq[counts == 1])
    if bverts.size == 0:
        return np.ones(part.n_vertices, dtype=bool)
    d, _ = cKDTree(part.vertices[bverts]).query(part.vertices, workers=-1)
    keep = d > distance
    return keep if keep.sum() >= 0.1 * part.n_vertices else d >= np.quantile(d, 0.5)


def shot_candidate(D_part: np.ndarray, D_whole: np.ndarray, evecs_part: np.ndarray, mass_part: np.ndarray,
                   evecs_whole: np.ndarray, mass_whole: np.ndarray, k_part: int, k_whole: int, rank_at_k: float,
                   part_weight: np.ndarray | None = None, w_slant: float = 1.0) -> np.ndarray:
    """Slanted-diagonal C-step on SHOT: ``C (k_part, k_whole)``.

    ``evecs_* (n, >=k)`` mass-orthonormal for ``mass_* (n,)`` (both on the whole's scale);
    ``rank_at_k``: the part's rank scaled to ``k_whole`` (the slope of the diagonal);
    ``part_weight (n_part,)`` optional per-vertex weights (e.g. 0 near the cut, where SHOT
    misses half its support).
    """
    from nrp_core.fmaps.partial import _solve_slanted, slanted_weight

    w = mass_part if part_weight is None else mass_part * part_weight
    A = evecs_part[:, :k_part].T @ (w[:, None] * D_part)
    B = evecs_whole[:, :k_whole].T @ (mass_whole[:, None] * D_whole)
    nrm = np.linalg.norm(A, axis=0) + np.linalg.norm(B, axis=0) + 1e-30
    A, B = A / nrm, B / nrm
    W = slanted_weight(k_part, k_whole, rank_at_k)
    return _solve_slanted(A, B, W, 1.0, w_slant)


def shot_coefficients(D_part: np.ndarray, D_whole: np.ndarray, evecs_part: np.ndarray, mass_part: np.ndarray,
                      evecs_whole: np.ndarray, mass_whole: np.ndarray, k_part: int, k_whole: int,
                      part_weight: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Column-normalised SHOT coefficients ``A (k_part, 352)``, ``B (k_whole, 352)`` (``C B ~ A``)."""
    w = mass_part if part_weight is None else mass_part * part_weight
    A = evecs_part[:, :k_part].T @ (w[:, None] * D_part)
    B = evecs_whole[:, :k_whole].T @ (mass_whole[:, None] * D_whole)
    nrm = np.linalg.norm(A, axis=0) + np.linalg.norm(B, axis=0) + 1e-30
    return A / nrm, B / nrm


def shot_agreement(T: np.ndarray, D_part: np.ndarray, D_whole: np.ndarray, rows: np.ndarray) -> float:
    """Median over part vertices ``rows`` of ``||D_part[i] - D_whole[T[i]]||`` (``T (n_part,)`` int64)."""
    diff = D_part[rows].astype(np.float64) - D_whole[T[rows]].astype(np.float64)
    return float(np.median(np.linalg.norm(diff, axis=1)))

"""SHOT of two shapes on one support ball, and how well a map between them preserves it.

SHOT (a local extrinsic histogram, pose invariant, right-handed) of a part only changes
within one support radius of its cut, unlike its spectral descriptors. Part-to-whole and
partial-to-partial matching compare descriptors across the two shapes, so both must use the
same absolute support radius:

- :func:`shot_pair`: SHOT of both shapes with ONE absolute support radius, ``float32``;
- :func:`interior_mask`: the part's vertices farther than a distance from its boundary
  (where SHOT sees its whole support);
- :func:`shot_agreement`: the median SHOT distance between part vertices and their images, a
  basis-free score to rank candidate maps coming from different descriptors (lower is better).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from nrp_core.descriptors.shot import shot
from nrp_core.mesh.shape import Shape


def shot_pair(source: Shape, target: Shape, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """SHOT ``(n_s, 352)``, ``(n_t, 352)`` float32 of both shapes with one absolute ``radius`` (model units)."""
    return (
        shot(source, radius=radius, units="absolute", dtype=np.float32),
        shot(target, radius=radius, units="absolute", dtype=np.float32),
    )


def interior_mask(part: Shape, distance: float) -> np.ndarray:
    """``(n_part,) bool``: vertices farther than ``distance`` (model units, Euclidean) from the
    part's boundary vertices (all True on a closed part); when fewer than a tenth of the part
    is that far, the half of the part farthest from the boundary."""
    bverts = np.flatnonzero(part.boundary_mask)
    if bverts.size == 0:
        return np.ones(part.n_vertices, dtype=bool)
    d, _ = cKDTree(part.vertices[bverts]).query(part.vertices, workers=-1)
    keep = d > distance
    return keep if keep.sum() >= 0.1 * part.n_vertices else d >= np.quantile(d, 0.5)


def shot_agreement(T: np.ndarray, D_part: np.ndarray, D_whole: np.ndarray, rows: np.ndarray) -> float:
    """Median over part vertices ``rows`` of ``||D_part[i] - D_whole[T[i]]||`` (``T (n_part,)`` int64)."""
    diff = D_part[rows].astype(np.float64) - D_whole[T[rows]].astype(np.float64)
    return float(np.median(np.linalg.norm(diff, axis=1)))

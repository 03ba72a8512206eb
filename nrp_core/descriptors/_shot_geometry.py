"""Geometry helpers for SHOT: vertex normals and fixed-radius neighbour pairs.

Private to :mod:`nrp_core.descriptors.shot`.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from nrp_core.mesh.shape import area_weighted_vertex_normals


def area_weighted_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit vertex normals ``(n, 3) float64``: sum of adjacent face normals weighted by area.

    ``vertices`` ``(n, 3) float64``, ``faces`` ``(m, 3) int64``. A vertex in no face (or
    whose faces cancel) gets a zero normal. The one implementation is the mesh package's.
    """
    return area_weighted_vertex_normals(vertices, faces)


def unit_rows(a: np.ndarray) -> np.ndarray:
    """Rows of ``a`` ``(n, 3)`` scaled to unit length (zero rows stay zero)."""
    norm = np.linalg.norm(a, axis=1)
    return a / np.where(norm > 0, norm, 1.0)[:, None]


def ball_pairs(
    tree: cKDTree, centres: np.ndarray, radius: float, min_distance: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All points of ``tree`` within ``radius`` of each of ``centres`` ``(c, 3)``.

    Returns ``ii (p,) intp`` (row of ``centres``), ``jj (p,) intp`` (index into the
    tree's points) and ``dd (p,) float64`` distances, excluding pairs closer than
    ``min_distance`` (the centre itself). Order of pairs is unspecified.
    """
    ctree = cKDTree(centres)
    res = ctree.sparse_distance_matrix(tree, radius, output_type="ndarray")
    ii = res["i"]
    jj = res["j"]
    dd = res["v"]
    keep = dd > min_distance
    if not keep.all():
        ii, jj, dd = ii[keep], jj[keep], dd[keep]
    return ii.astype(np.intp, copy=False), jj.astype(np.intp, copy=False), dd

"""The weighted edge graph used for bounded (radius-limited) Dijkstra.

Shortest paths along mesh edges overestimate surface geodesics (on a regular
triangulation by up to 1/cos(30 deg) - 1 = 15 %, because paths can only turn in 60 deg
steps). ``shortcuts=True`` adds, for every manifold interior edge ``(a, b)`` with
opposite vertices ``c`` and ``d``, the edge ``(c, d)`` weighted by the length of the
straight segment from ``c`` to ``d`` in the unfolding of the two triangles, when that
segment crosses ``(a, b)``. That segment lies on the surface, so graph distances stay
upper bounds of the exact polyhedral geodesic, and path directions refine to 30 deg
steps (overestimate at most 1/cos(15 deg) - 1 = 3.5 % on a regular triangulation;
tests/test_geodesics.py compares it with ``igl.exact_geodesic``). The graph has ~12
stored entries per vertex with shortcuts (6 without).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from nrp_core.mesh.shape import Shape


def _unfolded_shortcuts(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(c, d, length)`` for manifold interior edges whose unfolded c-d segment crosses them."""
    n = v.shape[0]
    # half-edges (i -> j) of each face, with the opposite vertex k
    hi = np.concatenate([f[:, 0], f[:, 1], f[:, 2]])
    hj = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
    hk = np.concatenate([f[:, 2], f[:, 0], f[:, 1]])
    lo, hi_ = np.minimum(hi, hj), np.maximum(hi, hj)
    key = lo * n + hi_
    order = np.argsort(key, kind="stable")
    key_s = key[order]
    uniq, start, count = np.unique(key_s, return_index=True, return_counts=True)
    two = count == 2  # manifold interior edges only
    h1 = order[start[two]]
    h2 = order[start[two] + 1]
    a, b = lo[h1], hi_[h1]
    c, d = hk[h1], hk[h2]
    ok = c != d
    a, b, c, d = a[ok], b[ok], c[ok], d[ok]
    ab = np.linalg.norm(v[b] - v[a], axis=1)
    ac2 = np.sum((v[c] - v[a]) ** 2, axis=1)
    bc2 = np.sum((v[c] - v[b]) ** 2, axis=1)
    ad2 = np.sum((v[d] - v[a]) ** 2, axis=1)
    bd2 = np.sum((v[d] - v[b]) ** 2, axis=1)
    # planar unfolding: a = (0, 0), b = (|ab|, 0), c above, d below the x-axis
    xc = (ac2 - bc2 + ab**2) / (2 * ab)
    yc = np.sqrt(np.maximum(ac2 - xc**2, 0.0))
    xd = (ad2 - bd2 + ab**2) / (2 * ab)
    yd = np.sqrt(np.maximum(ad2 - xd**2, 0.0))
    denom = yc + yd
    good = denom > 0
    xcross = np.where(good, xc + (xd - xc) * yc / np.where(good, denom, 1.0), -1.0)
    cross = good & (xcross > 0) & (xcross < ab)
    length = np.sqrt((xc - xd) ** 2 + (yc + yd) ** 2)
    return c[cross], d[cross], length[cross]


def edge_graph(shape: Shape, shortcuts: bool = True) -> sp.csr_matrix:
    """``(n, n)`` symmetric CSR float64 graph: edge lengths (+ unfolded shortcuts), model units.

    Memoised on the shape. Every stored weight is strictly positive.
    """
    key = f"edge_graph:{bool(shortcuts)}"
    if key in shape._memo:
        return shape._memo[key]
    shape.require_faces("geodesic discs")
    v, n = shape.vertices, shape.n_vertices
    e = shape.edges
    i, j = e[:, 0], e[:, 1]
    w = np.linalg.norm(v[i] - v[j], axis=1)
    if shortcuts and shape.n_faces:
        c, d, ln = _unfolded_shortcuts(v, shape.faces)
        i = np.concatenate([i, np.minimum(c, d)])
        j = np.concatenate([j, np.maximum(c, d)])
        w = np.concatenate([w, ln])
    # duplicate pairs keep the shortest weight
    k = i * n + j
    order = np.lexsort((w, k))
    k, i, j, w = k[order], i[order], j[order], w[order]
    first = np.ones(k.size, dtype=bool)
    first[1:] = k[1:] != k[:-1]
    i, j, w = i[first], j[first], np.maximum(w[first], np.finfo(np.float64).tiny)
    g = sp.coo_matrix((np.concatenate([w, w]), (np.concatenate([i, j]), np.concatenate([j, i]))), shape=(n, n)).tocsr()
    g.sort_indices()
    shape._memo[key] = g
    return g

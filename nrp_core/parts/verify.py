"""Part-level isometric check of a dense part map against anchors in its trusted core.

Propagation checks consistency only inside discs of radius ``delta``, so a region far
from the sparse cluster it grew from can drift onto a wrong but locally consistent place (where isometry broke,
e.g. near a hip). Within one part geodesic distances are nearly preserved, so each
matched vertex ``v`` is compared with a few well-spread anchors ``c`` of the sparse
seed cluster: ``|d_T(f(v), f(c)) - d_Q(v, c)| / max(d_Q(v, c), delta)``; ``v`` is kept
when the median over anchors is at most ``max_distortion`` (``1 - c0`` by default).
Distances: edge-graph shortest paths (with shortcuts) on both shapes, truncated on the
target at twice the largest query distance.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse.csgraph import dijkstra

from nrp_core.geodesics import edge_graph
from nrp_core.mesh.shape import Shape


def spread_anchors(points: np.ndarray, xyz: np.ndarray, n: int) -> np.ndarray:
    """Up to ``n`` of ``points`` (vertex ids) chosen by Euclidean farthest-point order
    (first = nearest the centroid; deterministic)."""
    pts = np.unique(np.asarray(points, dtype=np.int64))
    if pts.size <= n:
        return pts
    x = xyz[pts]
    first = int(np.argmin(np.linalg.norm(x - x.mean(0), axis=1)))
    chosen = [first]
    d = np.linalg.norm(x - x[first], axis=1)
    for _ in range(n - 1):
        nxt = int(np.argmax(d))
        chosen.append(nxt)
        d = np.minimum(d, np.linalg.norm(x - x[nxt], axis=1))
    return pts[np.array(chosen)]


def anchor_consistent(
    f: np.ndarray,
    core_q: np.ndarray,
    query: Shape,
    target: Shape,
    delta: float,
    max_distortion: float,
    n_anchors: int = 8,
) -> np.ndarray:
    """``(n_q,) bool``: matched query vertices whose map agrees with the anchors (see module doc).

    ``f (n_q,) int64`` target vertex per query vertex (-1 none); ``core_q``: query
    vertices of the seed cluster (anchors are drawn from those still matched). Unmatched
    vertices are False; with fewer than 3 anchors every matched vertex is kept.
    """
    matched = f >= 0
    core = np.asarray(core_q, dtype=np.int64)
    core = core[matched[core]]
    anchors = spread_anchors(core, query.vertices, n_anchors)
    if anchors.size < 3:
        return matched.copy()
    dq = dijkstra(edge_graph(query), indices=anchors)
    lim = 2.0 * float(np.max(dq[np.isfinite(dq)]))
    dt = dijkstra(edge_graph(target), indices=f[anchors], limit=lim)
    mv = np.flatnonzero(matched)
    a = dq[:, mv]
    b = dt[:, f[mv]]
    err = np.abs(b - a) / np.maximum(a, delta)
    err[~np.isfinite(err)] = np.inf
    keep = np.zeros(f.size, dtype=bool)
    keep[mv] = np.median(err, axis=0) <= max_distortion
    return keep

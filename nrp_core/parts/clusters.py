"""Algorithm 1 of Tam et al. 2014: connected components of G(C, K), repeated diffusion pruning
inside each component with conflict-region removal (the tau rule), aggregation and
sorting by cluster size.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from nrp_core.mesh.areas import vertex_areas
from nrp_core.mesh.shape import Shape
from nrp_core.parts.pruning import diffusion_prune


def vertex_adjacency(shape: Shape) -> sp.csr_matrix:
    """``(n, n)`` boolean symmetric CSR edge adjacency (memoised on the shape)."""
    key = "parts:adjacency"
    if key not in shape._memo:
        e = shape.edges
        n = shape.n_vertices
        a = sp.coo_matrix((np.ones(2 * len(e), bool), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(n, n))
        shape._memo[key] = a.tocsr()
    return shape._memo[key]


def ring_ball(adj: sp.csr_matrix, seeds: np.ndarray, rings: int) -> np.ndarray:
    """``(n,) bool``: vertices at most ``rings`` edge hops from any seed (N(q, v) <= tau)."""
    inside = np.zeros(adj.shape[0], dtype=bool)
    inside[seeds] = True
    frontier = inside.copy()
    for _ in range(max(0, int(rings))):
        nxt = (adj @ frontier.astype(np.float32)) > 0
        nxt &= ~inside
        if not nxt.any():
            break
        inside |= nxt
        frontier = nxt
    return inside


def extract_clusters(
    cq: np.ndarray,
    ct: np.ndarray,
    k_mat: sp.csr_matrix,
    qd: sp.csr_matrix,
    target: Shape,
    query_area: float,
    *,
    tau_factor: float,
    min_cluster: int,
    tol: float,
    max_clusters: int,
    merge: bool = False,
    check: Callable[[], None] | None = None,
) -> tuple[list[np.ndarray], dict]:
    """Sparse clusters ``C'_i`` (arrays of correspondence indices), largest first.

    Returns ``(clusters, info)``; ``info`` holds component counts for the report.
    """
    n_c = cq.size
    ncomp, lab = connected_components(k_mat, directed=False)
    sizes = np.bincount(lab, minlength=ncomp)
    comps = [c for c in np.argsort(-sizes, kind="stable") if sizes[c] >= min_cluster]
    areas = vertex_areas(target)
    adj = vertex_adjacency(target)
    order_lab = np.argsort(lab, kind="stable")
    starts = np.concatenate([[0], np.cumsum(sizes)])
    out: list[np.ndarray] = []
    for c in comps:
        remaining = np.sort(order_lab[starts[c] : starts[c + 1]])
        found = 0
        while remaining.size >= min_cluster and found < max_clusters:
            if check is not None:
                check()
            ksub = k_mat[remaining][:, remaining]
            group, _ = diffusion_prune(cq[remaining], ct[remaining], ksub, qd, target.n_vertices, tol, merge=merge)
            if group.size < min_cluster:
                break
            members = remaining[group]
            out.append(members)
            found += 1
            s = np.unique(ct[members])
            area_s = max(float(areas[s].sum()), 1e-300)
            tau = tau_factor * np.sqrt(query_area / area_s)
            conflict = ring_ball(adj, s, int(np.floor(tau)))
            keep = ~conflict[ct[remaining]]
            keep[group] = False
            remaining = remaining[keep]
    out.sort(key=lambda m: -m.size)
    return out, {"components": int(ncomp), "components_used": len(comps), "n_correspondences": int(n_c)}

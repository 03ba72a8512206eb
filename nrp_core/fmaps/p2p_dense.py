"""Dense partial-to-partial map and both overlaps from sparse consistent matches (landmarks).

Step 2 of :mod:`nrp_core.fmaps.partial2partial`. Every vertex is described by its geodesic
distances to the landmarks of its own shape, ``a_l(x) = d_S(x, s_l)``, ``b_l(y) = d_T(y, t_l)``;
``x`` maps to the ``y`` minimising ``sum_l w_l(x) (a_l(x) - b_l(y))^2 / sum_l w_l(x)`` with
``w_l(x) = exp(-(a_l(x) / rho)^2)`` (near landmarks count more: far geodesics on a cut
piece are bent around the cut and across species they stretch). The same in the other
direction gives ``T -> S``; a source vertex is in the overlap when its round trip comes
back within ``cycle_tol`` (a vertex without counterpart maps to the other piece's cut and
comes back at the overlap's edge, as far from where it started as it is from the overlap),
and so is a target vertex. Everything is vectorised: one ``(n_s, L) x (L, n_t)`` product
per direction, in row blocks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph

from nrp_core.fmaps.p2p_sparse import geodesic_from
from nrp_core.geodesics.graph import edge_graph
from nrp_core.mesh.shape import Shape

_BLOCK = 1024


@dataclass
class DenseP2P:
    """``T (n_s,) int64`` target vertex per source vertex (internal ids, -1 off the overlap);
    ``T_full (n_s,)`` the map before the overlap cut; ``back (n_t,)`` the target -> source map;
    ``source_region (n_s,) bool``, ``target_region (n_t,) bool`` the estimated overlaps;
    ``cycle (n_s,) float64`` round-trip distance / scale; ``cost (n_s,)`` the matching cost / scale^2."""

    T: np.ndarray
    T_full: np.ndarray
    back: np.ndarray
    source_region: np.ndarray
    target_region: np.ndarray
    cycle: np.ndarray
    cost: np.ndarray


def weighted_nearest(A: np.ndarray, B: np.ndarray, rho: float, dtype=np.float64) -> tuple[np.ndarray, np.ndarray]:
    """For each row ``x`` of ``A (n_a, L)`` the row ``y`` of ``B (n_b, L)`` minimising
    ``sum_l w_l (A[x,l] - B[y,l])^2 / sum_l w_l``, ``w_l = exp(-(A[x,l]/rho)^2)``.

    Returns ``(idx (n_a,) int64, cost (n_a,) float64)``. Infinite entries (unreachable
    landmarks) get weight 0 on the A side and a large finite value on the B side. The cost
    expands to ``sum_l w_l a_l^2 + [w, -2 w a] . [b^2, b]``: one ``(block, 2L) x (2L, n_b)``
    product per row block, in ``dtype`` (``np.float32``: less memory traffic, for callers that
    only need the argmin; the returned cost is then accurate to ~1e-7 relative).
    """
    finA = np.isfinite(A)
    big = 10.0 * max(float(np.max(np.where(finA, A, 0.0))), float(np.max(np.where(np.isfinite(B), B, 0.0))), 1e-12)
    A0 = np.where(finA, A, 0.0)
    B0 = np.where(np.isfinite(B), B, big)
    W = np.where(finA, np.exp(-((A0 / rho) ** 2)), 0.0)
    W /= np.maximum(W.sum(1, keepdims=True), 1e-300)
    left = np.hstack([W, -2.0 * W * A0]).astype(dtype)  # (n_a, 2L)
    right = np.vstack([(B0 * B0).T, B0.T]).astype(dtype)  # (2L, n_b)
    const = (W * A0 * A0).sum(1)
    idx = np.empty(A.shape[0], dtype=np.int64)
    cost = np.empty(A.shape[0], dtype=np.float64)
    for s in range(0, A.shape[0], _BLOCK):
        c = left[s : s + _BLOCK] @ right
        j = np.argmin(c, axis=1)
        idx[s : s + _BLOCK] = j
        cost[s : s + _BLOCK] = np.maximum(c[np.arange(c.shape[0]), j] + const[s : s + _BLOCK], 0.0)
    return idx, cost


def boundary_distance(shape: Shape) -> np.ndarray:
    """``(n,) float64`` graph geodesic distance (model units) of every vertex to the mesh
    boundary (``inf`` on a closed mesh)."""
    bd = np.flatnonzero(shape.boundary_mask)
    if bd.size == 0:
        return np.full(shape.n_vertices, np.inf)
    return csgraph.dijkstra(edge_graph(shape), directed=False, indices=bd, min_only=True)


def components_touching(shape: Shape, mask: np.ndarray, seeds: np.ndarray, min_seeds: int = 1) -> np.ndarray:
    """``(n,) bool``: the vertices of ``mask (n,) bool`` whose connected component (edges with
    both ends in the mask) holds at least ``min_seeds`` of ``seeds`` (internal ids)."""
    e = shape.edges
    e = e[mask[e[:, 0]] & mask[e[:, 1]]]
    n = shape.n_vertices
    g = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    _, lab = csgraph.connected_components(g, directed=False)
    seeds = np.asarray(seeds, dtype=np.int64)
    seeds = seeds[mask[seeds]]
    cnt = np.bincount(lab[seeds], minlength=lab.max() + 1)
    return mask & (cnt[lab] >= min_seeds)


def dense_from_landmarks(
    source: Shape,
    target: Shape,
    src: np.ndarray,
    tgt: np.ndarray,
    scale: float,
    *,
    rho: float = 0.35,
    cycle_tol: float = 0.06,
    cost_tol: float | None = 0.045,
    cost_rel: float = 2.0,
    anchors: tuple[np.ndarray, np.ndarray] | None = None,
    min_anchors: int = 2,
    reach: float | None = None,
    ratio: float = 1.0,
    edge_band: float = 0.03,
    edge_cycle_tol: float | None = 0.02,
) -> DenseP2P:
    """Dense map and overlaps from landmark pairs ``src (L,)``/``tgt (L,)`` (internal ids).

    ``rho``, ``cycle_tol`` and ``cost_tol`` are fractions of ``scale`` (model units). A vertex is
    in its shape's overlap when its round trip is within ``cycle_tol`` and the root of its
    matching cost is below ``max(cost_tol, cost_rel * median over the landmarks)`` (a vertex
    off the overlap matches the other piece's cut, with a large distance mismatch; the
    landmarks' own cost measures how far from isometric the pair is). ``cost_tol=None``:
    round trip only. ``anchors``: ``(source ids, target ids)`` of trusted matches (default the
    landmarks): only the overlap components holding at least ``min_anchors`` of them are kept
    (a far piece of one shape can pair up with a far piece of the other by chance).
    ``reach`` (fraction of ``scale``): vertices farther than that from every landmark of their
    shape are left out (the overlap then grows from the landmarks by at most ``reach`` per call).
    ``ratio`` multiplies the target's geodesic distances (size difference of the two animals).
    A vertex whose image lies within ``edge_band`` of the other shape's boundary must come
    back within the tighter ``edge_cycle_tol`` (fractions of ``scale``): vertices just off
    the overlap all land on the other piece's cut and return at the overlap's edge, so the
    plain round trip would accept a band ``cycle_tol`` wide (``None``: no such test).
    """
    A = geodesic_from(source, src).T  # (n_s, L)
    B = geodesic_from(target, tgt).T * ratio  # (n_t, L), in source units
    fwd, cost = weighted_nearest(A, B, rho * scale)
    back, cost_b = weighted_nearest(B, A, rho * scale)
    vs, vt = source.vertices, target.vertices
    cyc_s = np.linalg.norm(vs - vs[back[fwd]], axis=1) / scale
    cyc_t = np.linalg.norm(vt - vt[fwd[back]], axis=1) / scale
    src_region = cyc_s < cycle_tol
    tgt_region = cyc_t < cycle_tol
    if edge_cycle_tol is not None:
        near_s = boundary_distance(source) < edge_band * scale
        near_t = boundary_distance(target) < edge_band * scale
        src_region &= ~(near_t[fwd] & (cyc_s >= edge_cycle_tol))
        tgt_region &= ~(near_s[back] & (cyc_t >= edge_cycle_tol))
    if cost_tol is not None:
        rs, rt = np.sqrt(cost) / scale, np.sqrt(cost_b) / scale
        lim = max(cost_tol, cost_rel * float(np.median(rs[np.asarray(src)])))
        src_region &= rs < lim
        tgt_region &= rt < lim
    if reach is not None:
        src_region &= np.min(A, axis=1) < reach * scale
        tgt_region &= np.min(B, axis=1) < reach * scale
    a_s, a_t = (src, tgt) if anchors is None else anchors
    src_region = components_touching(source, src_region, a_s, min_anchors)
    tgt_region = components_touching(target, tgt_region, a_t, min_anchors)
    T = np.where(src_region, fwd, -1)
    return DenseP2P(T, fwd, back, src_region, tgt_region, cyc_s, cost / scale**2)

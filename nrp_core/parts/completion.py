"""A found part made whole: every query vertex mapped, and the target region it covers.

Propagation (:mod:`nrp_core.parts.propagate`) grows a trusted but often incomplete map: on
a part meshed more coarsely or finely than the query, or one whose isometry breaks in
places, it stalls at a fraction of the query. What it did grow is enough to place the
part: ``A`` well-spread matched query vertices (anchors) and their targets give every
vertex *geodesic coordinates*, its edge-graph distances to the anchors (on the query
``Q (n_q, A)``, on the target ``T (n_t, A)``, both in model units). A near-isometric part
has nearly the same coordinates at corresponding points, so

- the query vertex ``v`` maps to the target vertex whose coordinates are nearest its own;
  the anchors are then chosen again among the best-agreeing ``keep_fraction`` of that map
  and the map recomputed, ``rounds`` times (a robust re-placement);
- the target vertex ``t`` belongs to the part when the query vertex ``q`` nearest its
  coordinates maps back within ``cycle_edges`` mean edge lengths of ``t`` (cycle
  consistency), and ``q`` is not on the query's cut border unless ``t``'s coordinates are
  within ``border_edges`` target edges of ``q``'s (beyond the cut, the nearest coordinates
  are the border's).

The whole part is the region; each of its vertices knows its query vertex (``inverse``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from nrp_core.geodesics import edge_graph, mean_edge_length
from nrp_core.mesh.shape import Shape
from nrp_core.parts.verify import spread_anchors


@dataclass
class WholePart:
    """``f (n_q,) int64``: target vertex (internal) per query vertex, -1 where no target is in
    reach; ``inverse (n_t,) int64``: query vertex (internal) per target vertex of the part's
    region, -1 outside it; ``agreement (n_q,) float32`` in [0, 1]: 1 minus the RMS mismatch
    of geodesic coordinates behind each ``f`` over the allowed mismatch (0 where
    unmatched); ``filled``: how many query vertices got their target here."""

    f: np.ndarray
    inverse: np.ndarray
    agreement: np.ndarray
    filled: int = 0

    @property
    def region(self) -> np.ndarray:
        """``(r,) int64`` the target vertices of the part, ascending."""
        return np.flatnonzero(self.inverse >= 0)


def border_band(shape: Shape, rings: int = 1) -> np.ndarray:
    """``(n,) bool``: vertices on an open border of ``shape`` or within ``rings`` edges of one."""
    band = shape.boundary_mask
    e = shape.edges
    for _ in range(max(0, rings)):
        band[e[band[e[:, 0]] | band[e[:, 1]]].ravel()] = True
    return band


def _coordinates(query: Shape, target: Shape, anchors_q: np.ndarray, anchors_t: np.ndarray, reach_factor: float):
    """``(Q (n_q, A), T (r, A), reach (r,) int64)``: geodesic coordinates of every query vertex
    and of the target vertices within ``reach_factor`` times the largest query coordinate of
    every anchor (those are the only candidates)."""
    dq = dijkstra(edge_graph(query), indices=anchors_q)
    finite = dq[np.isfinite(dq)]
    limit = reach_factor * float(finite.max()) if finite.size else 0.0
    dt = dijkstra(edge_graph(target), indices=anchors_t, limit=limit)
    reach = np.flatnonzero(np.isfinite(dt).all(axis=0))
    q = np.where(np.isfinite(dq), dq, 1e3 * max(limit, 1.0)).T
    return q, dt[:, reach].T, reach


def complete_part(
    query: Shape,
    target: Shape,
    f: np.ndarray,
    *,
    n_anchors: int = 32,
    rounds: int = 8,
    slack: float = 0.3,
    reach_factor: float = 1.3,
    cycle_edges: float = 4.0,
    keep_fraction: float = 0.6,
    border_edges: float = 1.0,
    keep_matched: bool = True,
    descriptors: tuple[np.ndarray, np.ndarray] | None = None,
    candidates: int = 8,
) -> WholePart | None:
    """The whole part behind the partial map ``f (n_q,) int64`` (target internal vertex per
    query internal vertex, -1 none) of ``query`` into ``target`` (see the module doc).

    ``n_anchors``: geodesic coordinates per vertex; ``rounds``: anchor choices (the first from
    ``f``, each later one from the previous complete map); ``slack``: the coordinate mismatch,
    as a fraction of a vertex's mean distance to the anchors, at which its ``agreement`` is 0;
    ``reach_factor``: how far beyond the query's own extent the target is searched;
    ``cycle_edges``, ``border_edges``, ``keep_fraction``: see the module doc;
    ``keep_matched``: vertices ``f`` matched keep their target (only the others are filled);
    ``descriptors``: ``(query (n_q, d), target (n_t, d))`` float rows (e.g. SHOT): each query
    vertex then takes, of its ``candidates`` coordinate-nearest targets within one target edge
    of the nearest, the one whose descriptor is closest.
    None when ``f`` has fewer than 4 matched vertices (no placement to complete).
    """
    f = np.asarray(f, dtype=np.int64)
    matched = np.flatnonzero(f >= 0)
    if matched.size < 4:
        return None
    # the query's graph component holding most matches (an isolated vertex or a loose piece
    # has no geodesic coordinates relative to the others)
    _, comp = connected_components(edge_graph(query), directed=False)
    main = comp == np.bincount(comp[matched]).argmax()
    if main[matched].sum() < 4:
        return None
    edge_q, edge_t = mean_edge_length(query), mean_edge_length(target)
    current, src = f, matched[main[matched]]
    for _ in range(max(1, rounds)):
        anchors = spread_anchors(src, query.vertices, n_anchors)
        q, t, reach = _coordinates(query, target, anchors, current[anchors], reach_factor)
        if reach.size == 0:
            return None
        dist, j = cKDTree(t).query(q)
        current = np.where(main, reach[j], -1)
        # the next anchors from the better-agreeing part of this map (a robust re-placement)
        src = np.flatnonzero(main & (dist <= np.quantile(dist[main], keep_fraction)))
    if descriptors is not None and candidates > 1:
        # where several target vertices fit the coordinates about as well (within a target edge),
        # the descriptor decides (geodesic coordinates blur where isometry bends)
        dq_desc, dt_desc = descriptors
        dk, jk = cKDTree(t).query(q, k=min(candidates, len(t)))
        cand = reach[jk]  # (n_q, c) target vertices
        d2 = np.einsum("qcd,qcd->qc", dt_desc[cand] - dq_desc[:, None, :], dt_desc[cand] - dq_desc[:, None, :])
        d2 = np.where(dk <= dk[:, :1] + edge_t, d2, np.inf)
        pick = np.argmin(d2, axis=1)
        current = np.where(main, cand[np.arange(len(cand)), pick], -1)
        dist = dk[np.arange(len(cand)), pick]
    scale = np.sqrt(q.shape[1])
    allowed = slack * np.maximum(q.mean(axis=1), edge_q)  # (n_q,) per query vertex
    agreement = np.where(main, np.clip(1.0 - dist / scale / allowed, 0.0, 1.0), 0.0).astype(np.float32)
    out = current.copy()
    if keep_matched:
        out[matched] = f[matched]
    back, qi = cKDTree(q[main]).query(t)
    qi = np.flatnonzero(main)[qi]
    back /= scale
    # a target vertex is in the part when the query vertex nearest its coordinates maps back
    # close to it (cycle consistency) and is not on the query's cut border (beyond the cut,
    # the nearest coordinates are the border's) unless it is within a target edge of them
    returns = np.linalg.norm(target.vertices[reach] - target.vertices[out[qi]], axis=1) <= cycle_edges * max(
        edge_q, edge_t
    )
    inside = returns & ((~border_band(query)[qi]) | (back <= border_edges * edge_t))
    inverse = np.full(target.n_vertices, -1, dtype=np.int64)
    inverse[reach[inside]] = qi[inside]
    return WholePart(out, inverse, agreement, int((out >= 0).sum() - matched.size))


@dataclass
class PartMaps:
    """What a reported part carries: ``f (n_q,) int64`` and ``confidence (n_q,) float32`` per query
    vertex, ``inverse (n_t,) int64`` per target vertex (see :class:`WholePart`), ``filled``."""

    f: np.ndarray
    confidence: np.ndarray
    inverse: np.ndarray
    filled: int


def whole_or_partial(whole: WholePart | None, f: np.ndarray, confidence: np.ndarray, n_target: int) -> PartMaps:
    """The maps of a part: its completion where there is one (filled vertices' confidence is
    their geodesic-coordinate agreement), else the partial map ``f`` with its image as region."""
    if whole is None:
        inverse = np.full(n_target, -1, dtype=np.int64)
        ok = np.flatnonzero(f >= 0)
        inverse[f[ok]] = ok
        return PartMaps(f, confidence, inverse, 0)
    conf = np.where(f >= 0, confidence, whole.agreement).astype(np.float32)
    conf[whole.f < 0] = 0.0
    return PartMaps(whole.f, conf, whole.inverse, whole.filled)

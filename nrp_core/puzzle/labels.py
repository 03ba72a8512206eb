"""Virtual template: grow a global labelling from a reference piece (the thesis's scheme).

Label space: every label is a vertex of the piece that founded it (``founder[L]``,
``founder_vertex[L]``). The reference founds a label per vertex; each piece that joins votes,
per vertex, for the label of its counterpart in every piece already labelled (weight:
pairwise confidence x pair overlap), takes the winning label where the vote is clear and
founds new labels where it has no counterpart (the template grows by the piece's new
surface). Pair maps are then READ from the labels, so they are cycle-consistent by
construction: i -> j -> k -> i returns to a vertex with the same label.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from nrp_core.mesh.shape import Shape


def _group_max(keys: np.ndarray, vals: np.ndarray, weights: np.ndarray, n_keys: int):
    """Per key (vertex), the value (label) with the largest summed weight and its share.

    ``keys, vals (m,) int64``, ``weights (m,) float64`` -> ``best (n_keys,) int64`` (-1 none),
    ``share (n_keys,) float64`` winning weight / total weight.
    """
    best = np.full(n_keys, -1, dtype=np.int64)
    share = np.zeros(n_keys)
    if keys.size == 0:
        return best, share
    order = np.lexsort((vals, keys))
    k, v, w = keys[order], vals[order], weights[order]
    new = np.r_[True, (k[1:] != k[:-1]) | (v[1:] != v[:-1])]
    gid = np.cumsum(new) - 1
    gw = np.bincount(gid, weights=w)
    gk, gv = k[new], v[new]
    tot = np.bincount(gk, weights=gw, minlength=n_keys)
    o2 = np.lexsort((-gw, gk))  # per vertex, heaviest label first
    first = np.r_[True, gk[o2][1:] != gk[o2][:-1]]
    sel = o2[first]
    best[gk[sel]] = gv[sel]
    share[gk[sel]] = gw[sel] / np.maximum(tot[gk[sel]], 1e-300)
    return best, share


def grow_labels(pieces: list[Shape], maps: dict, weights: np.ndarray, active: list[int], *, min_share: float = 0.5):
    """Labels for every piece in ``active`` (others get -1), grown from the best-connected piece.

    ``maps[(i, j)]``: :class:`~nrp_core.puzzle.pairwise.PairMap` (internal indices);
    ``weights (N, N)``: pair strengths (0 = no overlap). Returns ``labels`` (list of int64
    (n_i,) internal), ``confidence`` (list of float64 (n_i,)), ``reference``, ``order``,
    ``founder (L,)`` and ``founder_vertex (L,)``.
    """
    labels = [np.full(p.n_vertices, -1, dtype=np.int64) for p in pieces]
    conf = [np.zeros(p.n_vertices) for p in pieces]
    if not active:
        return labels, conf, -1, [], np.zeros(0, np.int64), np.zeros(0, np.int64)
    W = weights.copy()
    sub = W[np.ix_(active, active)].sum(axis=1)
    ref = active[int(np.argmax(sub))]
    founder, fvert = [np.full(pieces[ref].n_vertices, ref)], [np.arange(pieces[ref].n_vertices)]
    labels[ref] = np.arange(pieces[ref].n_vertices, dtype=np.int64)
    conf[ref][:] = 1.0
    n_lab = pieces[ref].n_vertices
    done, order = [ref], [ref]
    todo = [i for i in active if i != ref]
    while todo:
        k = max(todo, key=lambda t: W[t, done].sum())
        keys, vals, ws = [], [], []
        for j in done:
            m = maps.get((k, j))
            if m is None or W[k, j] <= 0:
                continue
            src = np.flatnonzero(m.T >= 0)
            lab = labels[j][m.T[src]]
            okl = lab >= 0
            keys.append(src[okl])
            vals.append(lab[okl])
            ws.append(m.confidence[src[okl]] * W[k, j] + 1e-6)
        if keys:
            best, share = _group_max(
                np.concatenate(keys), np.concatenate(vals), np.concatenate(ws), pieces[k].n_vertices
            )
        else:
            best, share = np.full(pieces[k].n_vertices, -1, np.int64), np.zeros(pieces[k].n_vertices)
        take = (best >= 0) & (share >= min_share)
        labels[k][take] = best[take]
        conf[k][take] = share[take]
        new = np.flatnonzero(~take)
        labels[k][new] = n_lab + np.arange(new.size)
        conf[k][new] = np.where(best[new] >= 0, 0.25, 1.0)  # founded here: own surface
        founder.append(np.full(new.size, k))
        fvert.append(new)
        n_lab += new.size
        done.append(k)
        order.append(k)
        todo.remove(k)
    return labels, conf, ref, order, np.concatenate(founder), np.concatenate(fvert)


def maps_from_labels(
    pieces: list[Shape],
    labels: list[np.ndarray],
    founder: np.ndarray,
    founder_vertex: np.ndarray,
    i: int,
    j: int,
    *,
    radius: float = 0.02,
) -> np.ndarray:
    """Cycle-consistent map piece i -> piece j ``(n_i,) int64`` internal, -1 none.

    A vertex of i goes to the vertex of j carrying the same label; when j lacks that exact
    label, to the j-vertex whose label's founding vertex is nearest (within ``radius`` x
    sqrt(area) of the founding piece, Euclidean there) to the wanted label's founding vertex.
    """
    li, lj = labels[i], labels[j]
    out = np.full(li.shape[0], -1, dtype=np.int64)
    okj = lj >= 0
    if not okj.any():
        return out
    n_lab = founder.shape[0]
    rep = np.full(n_lab, -1, dtype=np.int64)
    vj = np.flatnonzero(okj)
    rep[lj[vj]] = vj
    want = np.flatnonzero(li >= 0)
    L = li[want]
    direct = rep[L]
    out[want] = direct
    miss = direct < 0
    if miss.any():
        Lm = L[miss]
        for p in np.unique(founder[Lm]):
            sel = founder[Lm] == p
            present = np.flatnonzero((founder == p) & (rep >= 0))
            if present.size == 0:
                continue
            Vp = pieces[p].vertices
            tree = cKDTree(Vp[founder_vertex[present]])
            d, nn = tree.query(Vp[founder_vertex[Lm[sel]]], k=1, distance_upper_bound=radius * pieces[p].sqrt_area)
            hit = np.isfinite(d)
            idx = np.flatnonzero(miss)[sel]
            out[want[idx[hit]]] = rep[present[nn[hit]]]
    return out

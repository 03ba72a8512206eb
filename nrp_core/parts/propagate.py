"""Algorithm 2 of Tam et al. 2014: dense correspondences grown from a sparse cluster.

Each round: Propose (Section 6.1) ``h`` candidates for every unmatched query vertex
that has matched query vertices within ``delta`` (the ``n_anchors`` nearest of them; the
paper uses all): target vertices inside *all* the anchors' target discs, ranked by
``mu(v, k) = sum_a |d_g(v, q_a) - d_g(k, t_a)|``; rebuild K over current + proposed
correspondences with the SHOT similarity on its diagonal (Section 6.2); diffusion
pruning keeps the largest single-source group. Stops when the matched set repeats.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from nrp_core.parts.consistency import consistency_matrix
from nrp_core.parts.discs import DiscStore
from nrp_core.parts.pruning import diffusion_prune
from nrp_core.parts.raw import descriptor_sq_dist


@dataclass
class DensePart:
    """``f (n_q,) int64`` target vertex per query vertex (-1 none); ``confidence (n_q,) float32``
    in [0, 1] (fraction of matched query neighbours within delta that are K-consistent; 0
    where unmatched); ``rounds``: propagation rounds run."""

    f: np.ndarray
    confidence: np.ndarray
    rounds: int


def propose(f: np.ndarray, dq: np.ndarray, store: DiscStore, h: int, n_anchors: int) -> tuple[np.ndarray, np.ndarray]:
    """``(v (p,) int64, k (p,) int64)``: up to ``h`` proposals per unmatched query vertex."""
    matched = np.flatnonzero(f >= 0)
    free = np.flatnonzero(f < 0)
    if matched.size == 0 or free.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    sub = dq[np.ix_(free, matched)]
    reach = np.isfinite(sub)
    has = reach.any(axis=1)
    free, sub = free[has], sub[has]
    if free.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    na = min(n_anchors, matched.size)
    near = (
        np.argpartition(sub, na - 1, axis=1)[:, :na]
        if na < matched.size
        else np.tile(np.arange(matched.size), (free.size, 1))
    )
    dnear = np.take_along_axis(sub, near, axis=1)
    vi, ai = np.nonzero(np.isfinite(dnear))
    anchor_q = matched[near[vi, ai]]
    d_va = dnear[vi, ai]
    n_anch = np.bincount(vi, minlength=free.size)
    anchor_t = f[anchor_q]
    ut, inv = np.unique(anchor_t, return_inverse=True)
    pos, vert, dist = store.rows(ut)
    o = np.argsort(pos, kind="stable")
    pos, vert, dist = pos[o], vert[o], dist[o]
    cnt = np.bincount(pos, minlength=ut.size)
    st = np.concatenate([[0], np.cumsum(cnt)[:-1]])
    per = cnt[inv]
    idx = np.repeat(st[inv] - np.concatenate([[0], np.cumsum(per)[:-1]]), per) + np.arange(per.sum())
    e_v = np.repeat(vi, per)
    e_k = vert[idx]
    e_mu = np.abs(np.repeat(d_va, per) - dist[idx])
    key = e_v * store.n + e_k
    uk, kinv = np.unique(key, return_inverse=True)
    kcount = np.bincount(kinv)
    kmu = np.bincount(kinv, weights=e_mu)
    kv = uk // store.n
    full = kcount == n_anch[kv]
    uk, kv, kmu = uk[full], kv[full], kmu[full]
    o = np.lexsort((uk, kmu, kv))
    kv, uk = kv[o], uk[o]
    first = np.concatenate([[0], np.flatnonzero(np.diff(kv)) + 1]) if kv.size else np.zeros(0, np.int64)
    rank = np.arange(kv.size) - np.repeat(first, np.diff(np.concatenate([first, [kv.size]])))
    take = rank < h
    return free[kv[take]], (uk[take] % store.n).astype(np.int64)


def shot_diagonal(cq: np.ndarray, ct: np.ndarray, desc_q: np.ndarray, desc_t: np.ndarray) -> np.ndarray:
    """Section 6.2: ``K(a, a)`` = min-max normalised ``1 / |s(q) - s(t)|^2`` over the set."""
    ds = 1.0 / np.maximum(descriptor_sq_dist(desc_q[cq], desc_t[ct]).astype(np.float64), 1e-12)
    lo, hi = ds.min(initial=np.inf), ds.max(initial=-np.inf)
    return (ds - lo) / (hi - lo) if hi > lo else np.ones_like(ds)


def local_confidence(f: np.ndarray, dq: np.ndarray, qd: sp.csr_matrix, store, target_xyz, delta, c0) -> np.ndarray:
    """``(n_q,) float32``: for each matched v, consistent / all matched query neighbours within delta."""
    matched = np.flatnonzero(f >= 0)
    conf = np.zeros(f.size, dtype=np.float32)
    if matched.size == 0:
        return conf
    k_mat = consistency_matrix(matched, f[matched], dq, store, target_xyz, delta, c0)
    deg = np.diff(k_mat.indptr)
    loc = np.isfinite(dq[np.ix_(matched, matched)]).sum(axis=1) - 1
    conf[matched] = np.where(loc > 0, deg / np.maximum(loc, 1), 0.0)
    return conf


def link_pattern(dq: np.ndarray, n_link: int, query_fps: np.ndarray) -> tuple[np.ndarray, sp.csr_matrix]:
    """Query pairs that may link in the propagation K: within ``delta`` and with at least
    one end among the first ``n_link`` FPS samples (``query_fps``), so K has ~n_link
    links per vertex instead of a whole disc. Returns ``(mask (n_q, n_q) bool, CSR pattern)``.
    """
    ins = np.zeros(dq.shape[0], dtype=bool)
    ins[query_fps[:n_link]] = True
    mask = np.isfinite(dq) & (ins[:, None] | ins[None, :])
    return mask, sp.csr_matrix(mask)


def propagate(
    seed_q: np.ndarray,
    seed_t: np.ndarray,
    dq: np.ndarray,
    qd: sp.csr_matrix,
    store: DiscStore,
    target_xyz: np.ndarray,
    desc_q: np.ndarray,
    desc_t: np.ndarray,
    *,
    delta: float,
    c0: float,
    h: int,
    n_anchors: int,
    tol: float,
    max_rounds: int,
    pair_mask: np.ndarray | None = None,
    min_growth: float = 0.01,
    max_d2: float | None = None,
    check: Callable[[], None] | None = None,
) -> DensePart:
    """Grow the sparse cluster ``(seed_q, seed_t)`` into a dense map (see module doc).

    ``qd`` / ``pair_mask``: the query pairs that may link in K (see :func:`link_pattern`).
    ``max_d2``: proposals with a larger squared descriptor distance are not considered.
    """
    n_q = dq.shape[0]
    f = np.full(n_q, -1, dtype=np.int64)
    f[seed_q] = seed_t
    rounds = 0
    best = -1
    stale = 0
    for rounds in range(1, max_rounds + 1):  # noqa: B007 (the count is returned after the loop)
        if check is not None:
            check()
        pv, pk = propose(f, dq, store, h, n_anchors)
        if max_d2 is not None and pv.size:
            good = descriptor_sq_dist(desc_q[pv], desc_t[pk]) <= max_d2
            pv, pk = pv[good], pk[good]
        matched = np.flatnonzero(f >= 0)
        cq = np.concatenate([matched, pv])
        ct = np.concatenate([f[matched], pk])
        k_mat = consistency_matrix(cq, ct, dq, store, target_xyz, delta, c0, pair_mask)
        diag = shot_diagonal(cq, ct, desc_q, desc_t)
        seeded = np.arange(cq.size) < matched.size
        group, _ = diffusion_prune(cq, ct, k_mat, qd, store.n, tol, diag=diag, seeded=seeded)
        g = np.full(n_q, -1, dtype=np.int64)
        g[cq[group]] = ct[group]
        if np.array_equal(g, f):
            break
        f = g
        size = int((f >= 0).sum())
        # |C| stopped changing (Tam et al. 2014: "while |C| is changing"), up to 1 % of the query
        stale = stale + 1 if size <= best + max(1, min_growth * n_q) else 0
        best = max(best, size)
        if stale >= 1:
            break
    conf = local_confidence(f, dq, qd, store, target_xyz, delta, c0)
    return DensePart(f, conf, rounds)


def null_distance(desc: np.ndarray, n_pairs: int = 20000, seed: int = 0) -> float:
    """Median squared descriptor distance between random pairs of the query's own
    vertices (rows of ``desc (n, d)``; all-zero rows, i.e. empty supports, left out):
    the level of an uninformative match. Deterministic (fixed seed)."""
    ok = np.flatnonzero(np.einsum("ij,ij->i", desc, desc) > 0)
    if ok.size < 2:
        return float("inf")
    rng = np.random.default_rng(seed)
    a = ok[rng.integers(0, ok.size, n_pairs)]
    b = ok[rng.integers(0, ok.size, n_pairs)]
    keep = a != b
    return float(np.median(descriptor_sq_dist(desc[a[keep]], desc[b[keep]])))


def trim_by_descriptor(part: DensePart, desc_q: np.ndarray, desc_t: np.ndarray, max_d2: float) -> DensePart:
    """Drop correspondences whose squared descriptor distance exceeds ``max_d2`` (no
    better than chance: e.g. where local isometry failed and propagation went astray)."""
    f = part.f.copy()
    mv = np.flatnonzero(f >= 0)
    bad = mv[descriptor_sq_dist(desc_q[mv], desc_t[f[mv]]) > max_d2]
    f[bad] = -1
    conf = part.confidence.copy()
    conf[bad] = 0.0
    return DensePart(f, conf, part.rounds)

"""Sparse, isometrically consistent matches between two partial shapes (overlap unknown).

Step 1 of partial-to-partial matching (:mod:`nrp_core.fmaps.partial2partial`):

1. candidates: ``n_source`` Euclidean farthest-point samples of the source, each with its
   ``k_candidates`` nearest target samples (``n_target`` farthest-point samples) in SHOT space
   (one absolute support radius on both shapes, so the descriptors are comparable; SHOT's
   right-handed frame also tells a left leg from a right one);
2. consistency: candidate pairs ``a = (i, j)``, ``b = (k, l)`` agree when the geodesic
   distances ``d_S(i, k)`` and ``d_T(j, l)`` agree (Gaussian in their difference, tolerance
   ``sigma + rel * d``) for distances up to ``max_dist``; weighted by both descriptor
   affinities, the dominant cluster is the leading eigenvector of that matrix (spectral
   matching, Leordeanu & Hebert 2005);
3. selection: candidates by decreasing eigenvector score, kept when one-to-one and
   consistent with every kept one (greedy discretisation).

All distances are in model units; the tolerances are fractions of ``scale`` =
``sqrt(max(area_source, area_target))``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse.csgraph as csgraph

from nrp_core.geodesics.fps import farthest_point_samples
from nrp_core.geodesics.graph import edge_graph
from nrp_core.mesh.shape import Shape


@dataclass
class SparseMatches:
    """``src (m,) int64`` / ``tgt (m,) int64`` internal vertex ids of the kept matches, best
    first; ``score (m,) float64`` their descriptor affinities; ``scale`` the length unit used;
    ``ratio`` the factor that brings target geodesic distances to the source's (the animals
    of a pair may differ in size)."""

    src: np.ndarray
    tgt: np.ndarray
    score: np.ndarray
    scale: float
    ratio: float = 1.0


def geodesic_from(shape: Shape, sources: np.ndarray) -> np.ndarray:
    """``(len(sources), n) float64`` graph geodesic distances (edges + unfolded shortcuts), model units."""
    return csgraph.dijkstra(edge_graph(shape), directed=False, indices=np.asarray(sources, dtype=np.int64))


def _sq_dists(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * (a @ b.T)
    return np.maximum(d, 0.0)


def consistent_matches(
    source: Shape,
    target: Shape,
    desc_s: np.ndarray,
    desc_t: np.ndarray,
    *,
    n_source: int = 300,
    n_target: int = 600,
    k_candidates: int = 4,
    sigma: float = 0.04,
    rel: float = 0.15,
    max_dist: float = 0.6,
    min_dist: float = 0.05,
    thresh: float = 1.0,
    n_seeds: int = 40,
    n_hypotheses: int = 1,
    ratios: tuple[float, ...] = (1.0,),
    seed: int = 0,
    sample_geodesics: tuple[np.ndarray, np.ndarray] | None = None,
) -> SparseMatches | list[SparseMatches]:
    """The largest isometrically consistent set of SHOT matches (see the module docstring).

    ``desc_s (n_s, d)`` / ``desc_t (n_t, d)``: per-vertex descriptors (internal order).
    ``sigma``, ``max_dist``, ``min_dist``: fractions of ``scale``; ``rel``: relative tolerance on
    a geodesic distance (non-isometric pairs stretch distances, so it cannot be tight). Pairs of kept
    matches closer than ``min_dist`` on either side are not used as evidence (too short to
    tell), and one source sample keeps at most one match. With ``n_hypotheses > 1`` returns a
    list of up to that many distinct consistent sets, best (largest affinity sum) first.
    ``ratios``: target distances are multiplied by each in turn (size differences between
    the two animals); the best hypothesis over all of them wins. ``sample_geodesics``: the
    geodesic rows ``(n_source, n_s)``, ``(n_target, n_t)`` of the farthest-point samples
    (:func:`geodesic_from` of ``farthest_point_samples(vertices, n, seed)``), when the caller
    has them already.
    """
    scale = float(np.sqrt(max(source.area, target.area)))
    qs = farthest_point_samples(source.vertices, n_source, seed=seed)
    qt = farthest_point_samples(target.vertices, n_target, seed=seed)
    ds = np.asarray(desc_s[qs], dtype=np.float64)
    dt = np.asarray(desc_t[qt], dtype=np.float64)
    D2 = _sq_dists(ds, dt)
    k = min(k_candidates, qt.size)
    cand_t = np.argpartition(D2, k - 1, axis=1)[:, :k]
    ci = np.repeat(np.arange(qs.size), k)
    cj = cand_t.reshape(-1)
    dd = D2[ci, cj]
    aff = np.exp(-dd / (np.median(dd) + 1e-12))
    rows_s, rows_t = sample_geodesics or (geodesic_from(source, qs), geodesic_from(target, qt))
    a = rows_s[:, qs][ci][:, ci]  # (c, c) source distances between the candidates' samples
    b0 = rows_t[:, qt][cj][:, cj]  # (c, c) target distances
    same = (ci[:, None] == ci[None, :]) | (cj[:, None] == cj[None, :])
    fin = np.isfinite(a) & np.isfinite(b0)
    aff2 = np.multiply.outer(aff, aff)
    # the (c, c) float64 work arrays (26 MB each at c = 1800) are allocated once and updated in
    # place: first writes to fresh memory cost more than the arithmetic (see nrp_core.memory)
    b, lo, dif, M = (np.empty_like(a) for _ in range(4))
    hyps: list[tuple[float, np.ndarray, float]] = []
    for ratio in ratios:
        np.multiply(b0, ratio, out=b)
        np.minimum(a, b, out=lo)
        np.subtract(a, b, out=dif)
        np.abs(dif, out=dif)
        usable = lo < max_dist * scale  # before lo becomes tol = sigma * scale + rel * min(a, b)
        tol = lo
        np.multiply(lo, rel, out=tol)
        tol += sigma * scale
        comp = dif <= tol * thresh
        np.divide(dif, tol, out=M)
        np.square(M, out=M)
        M *= -0.5
        np.exp(M, out=M)
        np.maximum(a, b, out=b)
        usable &= fin
        usable &= b > min_dist * scale
        usable &= ~same
        M[~usable] = 0.0
        M *= aff2
        comp |= ~fin
        comp &= ~same
        x = _leading_eigenvector(M)
        for c0 in _seeds(x, aff, ci, n_seeds):
            kept = np.asarray(_grow(int(c0), M, comp), dtype=np.int64)
            hyps.append((float(aff[kept].sum()), kept, float(ratio)))
    hyps.sort(key=lambda h: -h[0])
    out: list[SparseMatches] = []
    taken: list[set] = []
    for _, kk, ratio in hyps:
        key = set(kk.tolist())
        if any(len(key & t) > 0.5 * min(len(key), len(t)) for t in taken):
            continue  # the same cluster grown from another seed
        taken.append(key)
        out.append(SparseMatches(qs[ci[kk]], qt[cj[kk]], aff[kk], scale, ratio))
        if len(out) >= n_hypotheses:
            break
    return out if n_hypotheses > 1 else out[0]


def _leading_eigenvector(M: np.ndarray, iters: int = 60) -> np.ndarray:
    """Power iteration on a symmetric non-negative ``M (c, c)``: ``(c,)`` non-negative, unit norm."""
    x = np.full(M.shape[0], 1.0 / np.sqrt(M.shape[0]))
    for _ in range(iters):
        y = M @ x
        n = np.linalg.norm(y)
        if n == 0:
            return x
        y /= n
        if np.linalg.norm(y - x) < 1e-7:
            return y
        x = y
    return x


def _seeds(x: np.ndarray, aff: np.ndarray, ci: np.ndarray, n: int) -> np.ndarray:
    """Up to ``n`` seed candidates: the best by eigenvector score and by descriptor affinity,
    at most one per source sample."""
    out: list[int] = []
    seen: set[int] = set()
    for order in (np.argsort(-x), np.argsort(-aff)):
        got = 0
        for c in order:
            if int(ci[c]) in seen:
                continue
            seen.add(int(ci[c]))
            out.append(int(c))
            got += 1
            if got >= n // 2:
                break
    return np.asarray(out, dtype=np.int64)


def _grow(c0: int, M: np.ndarray, comp: np.ndarray) -> list[int]:
    """Greedy consistent set from seed ``c0``: repeatedly add the candidate compatible with
    every kept one (``comp (c, c) bool``) that has the largest support ``sum_kept M``."""
    kept = [c0]
    ok = comp[c0].copy()
    support = M[c0].copy()
    while True:
        s = np.where(ok, support, -1.0)
        c = int(np.argmax(s))
        if s[c] <= 0:
            return kept
        kept.append(c)
        ok &= comp[c]
        support += M[c]

"""Raw correspondences C (Tam et al. 2014, Section 5.1): for each sampled query vertex, the target
vertices most similar by descriptor (SHOT by default).

``|C| = m |Q_s|`` with ``m = max(min_candidates, ceil(r% |Q|))`` candidates per sampled
query vertex (the paper's ``r% |Q|^2`` when every query vertex is sampled).
"""

from __future__ import annotations

import math

import numpy as np

from nrp_core.descriptors.shot import shot
from nrp_core.mesh.shape import Shape

#: squared-distance block size (query rows x target columns) of the nearest-neighbour search
_BLOCK = 8_000_000


def shot_features(shape: Shape, radius: float) -> np.ndarray:
    """``(n, 352) float32`` SHOT of every vertex with an absolute support ``radius`` (model units)."""
    return shot(shape, radius=radius, units="absolute", dtype=np.float32)


def candidates_per_vertex(n_query: int, n_target: int, r: float, min_candidates: int) -> int:
    return int(min(n_target, max(min_candidates, math.ceil(r / 100.0 * n_query))))


def descriptor_sq_dist(dq: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """``(a,) float32`` squared distances between paired rows ``dq[i]`` and ``dt[i]``."""
    return np.einsum("ij,ij->i", dq - dt, dq - dt, dtype=np.float32)


def raw_correspondences(
    desc_q: np.ndarray, desc_t: np.ndarray, m: int, groups: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Top-``m`` target rows per query row by Euclidean descriptor distance.

    ``desc_q (s, d)``, ``desc_t (n, d)`` float32. ``groups``: optional ``(g+1,) int64``
    row offsets of the target's meshes (a scene): the top ``m`` are then taken *in each
    mesh*, so a near-exact copy on one mesh cannot crowd every other mesh out of C.
    Returns ``(row (s*m*g,) int64 query row, col int64 target row, d2 float32 squared
    distance)``, grouped by query row, each row's candidates per mesh nearest first.
    Memory: blocks of ~8M distances (32 MB).
    """
    s, n = desc_q.shape[0], desc_t.shape[0]
    bounds = np.asarray([0, n] if groups is None else groups, dtype=np.int64)
    nt = np.einsum("ij,ij->i", desc_t, desc_t)
    step = max(1, _BLOCK // max(n, 1))
    cols, d2s = [], []
    for lo in range(0, s, step):
        a = desc_q[lo : lo + step]
        d2 = np.einsum("ij,ij->i", a, a)[:, None] + nt[None, :] - 2.0 * (a @ desc_t.T)
        bc, bd = [], []
        for g0, g1 in zip(bounds[:-1], bounds[1:]):
            seg = d2[:, g0:g1]
            mm = min(m, int(g1 - g0))
            if mm <= 0:
                continue
            part = (
                np.argpartition(seg, mm - 1, axis=1)[:, :mm]
                if mm < seg.shape[1]
                else np.tile(np.arange(seg.shape[1]), (a.shape[0], 1))
            )
            pd = np.take_along_axis(seg, part, axis=1)
            o = np.argsort(pd, axis=1, kind="stable")
            bc.append(np.take_along_axis(part, o, axis=1) + g0)
            bd.append(np.maximum(np.take_along_axis(pd, o, axis=1), 0.0))
        cols.append(np.concatenate(bc, axis=1))
        d2s.append(np.concatenate(bd, axis=1))
    per = cols[0].shape[1] if cols else 0
    col = np.concatenate(cols).reshape(-1).astype(np.int64)
    d2 = np.concatenate(d2s).reshape(-1).astype(np.float32)
    row = np.repeat(np.arange(s, dtype=np.int64), per)
    return row, col, d2

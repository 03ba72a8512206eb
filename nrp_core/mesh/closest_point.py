"""Closest points on triangles, as barycentric coordinates (any embedding dimension)."""

from __future__ import annotations

import numpy as np


def closest_point_barycentric(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Barycentric coordinates ``(n, 3)`` of the closest point to ``p`` on triangles ``abc``.

    All inputs ``(n, d)`` for any dimension d (Ericson's region test uses dot products
    only). Degenerate triangles fall back to the nearest corner.
    """
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = np.einsum("ij,ij->i", ab, ap), np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3, d4 = np.einsum("ij,ij->i", ab, bp), np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5, d6 = np.einsum("ij,ij->i", ab, cp), np.einsum("ij,ij->i", ac, cp)
    n = len(p)
    out = np.zeros((n, 3))
    done = np.zeros(n, dtype=bool)

    def put(mask, w):
        nonlocal done
        m = mask & ~done
        out[m] = w[m] if w.ndim == 2 else w
        done |= m

    put((d1 <= 0) & (d2 <= 0), np.array([1.0, 0.0, 0.0]))  # vertex a
    put((d3 >= 0) & (d4 <= d3), np.array([0.0, 1.0, 0.0]))  # vertex b
    put((d6 >= 0) & (d5 <= d6), np.array([0.0, 0.0, 1.0]))  # vertex c
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        v = d1 / (d1 - d3)
        put((vc <= 0) & (d1 >= 0) & (d3 <= 0), np.stack([1 - v, v, np.zeros(n)], 1))  # edge ab
        vb = d5 * d2 - d1 * d6
        w = d2 / (d2 - d6)
        put((vb <= 0) & (d2 >= 0) & (d6 <= 0), np.stack([1 - w, np.zeros(n), w], 1))  # edge ac
        va = d3 * d6 - d5 * d4
        w2 = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        put((va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0), np.stack([np.zeros(n), 1 - w2, w2], 1))  # edge bc
        denom = va + vb + vc
        v_in = vb / denom
        w_in = vc / denom
        put(np.ones(n, dtype=bool), np.stack([1 - v_in - w_in, v_in, w_in], 1))  # interior
    bad = ~np.all(np.isfinite(out), axis=1)
    if bad.any():  # degenerate: nearest corner
        dist = np.stack([np.sum(ap[bad] ** 2, 1), np.sum(bp[bad] ** 2, 1), np.sum(cp[bad] ** 2, 1)], 1)
        out[bad] = np.eye(3)[np.argmin(dist, 1)]
    return np.clip(out, 0.0, 1.0) / np.clip(out, 0.0, 1.0).sum(1, keepdims=True)

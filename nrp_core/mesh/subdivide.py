"""Midpoint subdivision of a triangle mesh, safe on any triangle soup.

libigl's ``upsample`` assumes an edge-manifold mesh; on edges shared by three or more faces
(some FAUST registrations have them) it writes out of bounds. This one needs no adjacency:
each edge's midpoint is found by an int64 key of its sorted vertex pair.
"""

from __future__ import annotations

import numpy as np


def subdivided(vertices: np.ndarray, faces: np.ndarray, levels: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """``levels`` rounds of midpoint subdivision (each triangle into four).

    ``vertices (n, 3) float64``, ``faces (m, 3) int64``; returns ``(V (n', 3) float64,
    F (4**levels * m, 3) int64)``: the original vertices first, then one midpoint per edge;
    the new faces keep each triangle's orientation.
    """
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    for _ in range(int(levels)):
        n = len(V)
        ends = np.stack([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]], axis=1).reshape(-1, 2)  # (3m, 2): ab, bc, ca
        lo, hi = ends.min(axis=1), ends.max(axis=1)
        edges, mid = np.unique(lo * n + hi, return_inverse=True)
        a, b = edges // n, edges % n
        V = np.concatenate([V, 0.5 * (V[a] + V[b])])
        m = (mid.reshape(-1, 3) + n).astype(np.int64)  # per face: ab, bc, ca midpoints
        ab, bc, ca = m[:, 0], m[:, 1], m[:, 2]
        x, y, z = F[:, 0], F[:, 1], F[:, 2]
        F = np.concatenate(
            [np.stack([x, ab, ca], 1), np.stack([y, bc, ab], 1), np.stack([z, ca, bc], 1), np.stack([ab, bc, ca], 1)]
        )
    return V, F

"""A placement- and unit-free frame of a surface, so that computations sensitive to coordinates
(iterative solves, greedy decimation) give one answer wherever and at whatever scale the
surface is."""

from __future__ import annotations

import numpy as np


def canonical_frame(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """``(centre (3,), axes (3, 3), scale)`` of a surface: its area-weighted centroid, its
    principal axes as columns (largest variance first, each signed so that the third moment
    along it is positive, right-handed) and ``sqrt(area)``.

    ``(V - centre) @ axes / scale`` is the same (up to rounding) for any rotation,
    translation and uniform scaling of ``V``, so a computation run in that frame, such as the
    elastic step's iterative solve (its Jacobi preconditioner and stopping rule see the
    coordinates), gives the same answer whatever the input's placement and units.
    """
    v0, v1, v2 = (vertices[faces[:, k]] for k in range(3))
    a = 0.5 * np.linalg.norm(np.cross(v1 - v0, v2 - v0), axis=1)
    centroids = (v0 + v1 + v2) / 3.0
    total = float(a.sum())
    centre = (a[:, None] * centroids).sum(0) / total
    X = centroids - centre
    _, axes = np.linalg.eigh((a[:, None] * X).T @ X / total)
    axes = axes[:, ::-1]
    skew = (a[:, None] * (X @ axes) ** 3).sum(0)
    axes = axes * np.where(skew < 0, -1.0, 1.0)
    if np.linalg.det(axes) < 0:
        axes[:, 2] *= -1.0
    return centre, axes, float(np.sqrt(total))


def on_grid(X: np.ndarray, bits: int = 30) -> np.ndarray:
    """``X`` rounded to multiples of ``2**-bits`` (same shape, float64)."""
    return np.round(X * 2.0**bits) / 2.0**bits

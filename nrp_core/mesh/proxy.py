"""Coarse stand-ins for fine meshes, and carrying points found on them back to the fine ones.

A proxy is a decimated copy (:func:`nrp_core.mesh.decimate.decimated`) that covers the same
surface with fewer vertices. Work done on proxies is lifted back vertex by vertex: a fine
vertex takes its closest point on the proxy (a triangle and barycentric weights), and any
per-corner quantity of that triangle, blended by the weights, becomes the fine vertex's.
"""

from __future__ import annotations

import numpy as np

from nrp_core.mesh.decimate import decimated
from nrp_core.mesh.shape import Shape


def proxy_of(shape: Shape, n_vertices: int, keep_ratio: float = 0.8) -> Shape:
    """``shape`` decimated to about ``n_vertices`` vertices, or ``shape`` itself when that
    would keep more than ``keep_ratio`` of its vertices (a small reduction is not worth a
    second tessellation)."""
    want = max(int(np.ceil(n_vertices)), 4)
    return decimated(shape, want) if want < keep_ratio * shape.n_vertices else shape


def blend_corner_points(
    corner_points: np.ndarray, bary: np.ndarray, corner_ok: np.ndarray, far: float
) -> tuple[np.ndarray, np.ndarray]:
    """Points blended from the images of a triangle's three corners.

    ``corner_points (n, 3, 3)``: each row's three corner images (model units);
    ``bary (n, 3)``: the weights (rows sum to 1); ``corner_ok (n, 3) bool``: corners that
    have an image (the others get weight 0 and the rest are renormalised); ``far``: when the
    images of a row's corners lie further than this from their blend in any coordinate (the
    triangle straddles a seam of the map), the row takes its heaviest corner's image instead
    of a point between unrelated places.

    Returns ``(points (n, 3) float64, ok (n,) bool)``; ``ok`` is False where no corner has an
    image (those rows' points are meaningless).
    """
    w = np.where(corner_ok, bary, 0.0)
    total = w.sum(axis=1)
    ok = total > 0
    w[ok] /= total[ok, None]
    blend = np.einsum("nc,ncd->nd", w, corner_points)
    spread = np.max(np.where(corner_ok[..., None], np.abs(corner_points - blend[:, None, :]), 0.0), axis=(1, 2))
    heavy = corner_points[np.arange(len(w)), np.argmax(w, axis=1)]
    return np.where((spread > far)[:, None], heavy, blend), ok


def blend_corner_values(values: np.ndarray, bary: np.ndarray, corner_ok: np.ndarray) -> np.ndarray:
    """``(n,)`` float64: per-row values ``(n, 3)`` blended by ``bary (n, 3)`` over the corners
    with ``corner_ok (n, 3)``; 0 where none has."""
    w = np.where(corner_ok, bary, 0.0)
    total = w.sum(axis=1)
    return np.where(total > 0, (w * values).sum(axis=1) / np.maximum(total, 1e-300), 0.0)

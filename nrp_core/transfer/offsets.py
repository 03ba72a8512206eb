"""Local frames for edit transfer: the rotation taking the source's surface to the target's.

For each target vertex i with surface point y_i on the source, the rotation R_i
(3 x 3, det +1) best maps the source offsets ``y_j - y_i`` of its topological
neighbours onto the target offsets ``x_j - x_i``, with the source normal at y_i pinned
to the target normal (orthogonal Procrustes, batched). An edit expressed as per-vertex
offsets d on the source then appears on the target as ``s_i R_i d(y_i)``, oriented by
the target's surface; ``s_i`` is the local size ratio when scaling is asked for.
"""

from __future__ import annotations

import numpy as np

from nrp_core.mesh.neighbourhoods import ring_pairs
from nrp_core.mesh.shape import Shape
from nrp_core.progress import tick
from nrp_core.transfer.surface_points import SurfacePoints

#: Target vertices whose rotations are fitted at once (their ring pairs, their 3 x 3 fits); a
#: larger mesh is done in chunks, with a progress tick after each, in bounded memory.
ROTATION_CHUNK = 100_000


def local_rotations(
    source: Shape, target: Shape, points: SurfacePoints, *, rings: int = 2, normal_weight: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Per target internal vertex: ``R`` ``(n_t, 3, 3)`` source->target rotations and
    ``scale`` ``(n_t,)`` local size ratios (target / source); identity and NaN where invalid."""
    n_t = target.n_vertices
    y = points.positions(source)  # (n_t, 3)
    ns = points.interpolate(source.faces, source.vertex_normals)
    ns /= np.maximum(np.linalg.norm(ns, axis=1, keepdims=True), 1e-300)
    nt = target.vertex_normals
    a, b = ring_pairs(target.edges, n_t, rings)  # grouped by a, ascending
    bounds = np.searchsorted(a, np.arange(0, n_t + ROTATION_CHUNK, ROTATION_CHUNK))
    R = np.tile(np.eye(3), (n_t, 1, 1))
    scale = np.full(n_t, np.nan)
    for c, lo in enumerate(range(0, n_t, ROTATION_CHUNK)):
        hi = min(lo + ROTATION_CHUNK, n_t)
        pa, pb = a[bounds[c] : bounds[c + 1]], b[bounds[c] : bounds[c + 1]]
        R[lo:hi], scale[lo:hi] = _fitted_rotations(
            pa - lo, pb, points.valid, target.vertices, y, nt[lo:hi], ns[lo:hi], lo, normal_weight
        )
        if n_t > ROTATION_CHUNK:
            tick(hi / n_t, "local frames")
    return R, scale


def _fitted_rotations(a, b, valid_point, X, Y, nt, ns, lo: int, normal_weight: float):
    """Rotations and size ratios of the ``m = len(nt)`` target vertices ``lo..lo+m-1`` from
    their ring pairs ``(a (p,) local ids, b (p,) target ids)``: ``(R (m, 3, 3), scale (m,))``."""
    m = len(nt)
    ok_pair = valid_point[a + lo] & valid_point[b]
    a, b = a[ok_pair], b[ok_pair]
    xo = X[b] - X[a + lo]
    yo = Y[b] - Y[a + lo]
    len_x = np.bincount(a, weights=np.sum(xo**2, 1), minlength=m)
    len_y = np.bincount(a, weights=np.sum(yo**2, 1), minlength=m)
    H = np.zeros((m, 3, 3))
    for r in range(3):
        for c in range(3):
            H[:, r, c] = np.bincount(a, weights=xo[:, r] * yo[:, c], minlength=m)
    w = normal_weight * len_x / np.maximum(np.bincount(a, minlength=m), 1)  # same units as H
    valid = valid_point[lo : lo + m] & (len_y > 0)
    H[valid] += w[valid, None, None] * nt[valid, :, None] * np.nan_to_num(ns[valid, None, :])
    R = np.tile(np.eye(3), (m, 1, 1))
    if valid.any():
        U, _, Vt = np.linalg.svd(H[valid])
        d = np.sign(np.linalg.det(U @ Vt))
        D = np.tile(np.eye(3), (len(d), 1, 1))
        D[:, 2, 2] = np.where(d == 0, 1.0, d)
        R[valid] = U @ D @ Vt
    scale = np.full(m, np.nan)
    scale[valid] = np.sqrt(len_x[valid] / len_y[valid])
    return R, scale


def carry_offsets(
    source: Shape,
    target: Shape,
    points: SurfacePoints,
    offsets: np.ndarray,
    *,
    scale_by_size: bool = False,
    rings: int = 2,
) -> np.ndarray:
    """Source per-vertex offsets ``(n_s, 3)`` carried to the target: ``(n_t, 3)``, NaN where no counterpart."""
    d_src = points.interpolate(source.faces, offsets)  # (n_t, 3) in source world coordinates
    R, s = local_rotations(source, target, points, rings=rings)
    out = np.einsum("nij,nj->ni", R, np.nan_to_num(d_src))
    if scale_by_size:
        out *= np.nan_to_num(s, nan=1.0)[:, None]
    out[~points.valid] = np.nan
    return out

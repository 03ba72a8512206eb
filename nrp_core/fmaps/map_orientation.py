"""Orientation test of a pointwise map: does it preserve or mirror the surface (left/right)?

A map between two consistently oriented surfaces that is a (near-)isometry either keeps the
orientation or reverses it; a left arm matched onto a right arm reverses it. For every source
triangle whose three corners are mapped, the image triangle's normal is compared with the
target's vertex normals at the image corners; the area-weighted fraction of agreeing triangles
is ~1 for an orientation-preserving map and ~0 for a mirrored one (0.5: no signal).
"""

from __future__ import annotations

import numpy as np

from nrp_core.mesh.shape import Shape


def orientation_score(source: Shape, target: Shape, T: np.ndarray) -> tuple[float, float]:
    """``(score in [0, 1], weight)`` for ``T (n_source,) int64`` internal target vertex or -1.

    ``score``: area-weighted fraction of mapped, non-degenerate source triangles whose image
    keeps the orientation. ``weight``: the source area those triangles cover (fraction of the
    source area); small weight means the score says little.
    """
    F = source.faces
    Tf = T[F]
    ok = np.all(Tf >= 0, axis=1)
    ok &= (Tf[:, 0] != Tf[:, 1]) & (Tf[:, 1] != Tf[:, 2]) & (Tf[:, 0] != Tf[:, 2])
    if not ok.any():
        return 0.5, 0.0
    Tf = Tf[ok]
    Vt = target.vertices
    n_img = np.cross(Vt[Tf[:, 1]] - Vt[Tf[:, 0]], Vt[Tf[:, 2]] - Vt[Tf[:, 0]])
    n_ref = target.vertex_normals[Tf].sum(axis=1)
    agree = np.einsum("ij,ij->i", n_img, n_ref) > 0
    w = source.face_areas[ok]
    return float(np.sum(w * agree) / max(np.sum(w), 1e-300)), float(np.sum(w) / max(source.area, 1e-300))

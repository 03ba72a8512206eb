"""Per-vertex areas of a triangle mesh."""

from __future__ import annotations

import numpy as np

from nrp_core.mesh.shape import Shape


def vertex_areas(shape: Shape) -> np.ndarray:
    """``(n,) float64`` barycentric vertex areas: a third of the area of each incident face (model units^2).

    Each vertex sums its faces' thirds in face order, so the result does not depend on how it is
    accumulated; 0 for a vertex no face uses (and for every vertex of a point cloud)."""
    return np.bincount(
        shape.faces.reshape(-1), weights=np.repeat(shape.face_areas / 3.0, 3), minlength=shape.n_vertices
    )

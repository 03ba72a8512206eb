"""Exact polyhedral geodesic distances (libigl's MMP implementation), for small meshes.

Cost per source grows roughly quadratically with the mesh size, so this is a reference for
tests and accuracy studies, not a production path; the size guard ``max_vertices`` makes
that explicit.
"""

from __future__ import annotations

import numpy as np

from nrp_core.errors import NRPInputError
from nrp_core.geodesics.heat import check_sources
from nrp_core.mesh.shape import Shape

EXACT_MAX_VERTICES = 20_000


def exact_geodesic(
    shape: Shape,
    sources: np.ndarray | int,
    targets: np.ndarray | None = None,
    *,
    max_vertices: int = EXACT_MAX_VERTICES,
) -> np.ndarray:
    """Exact distance from the nearest of ``sources`` to ``targets`` (default: all vertices).

    Returns ``(len(targets),) float64`` in model units (``(n,)`` when ``targets`` is None).
    """
    import igl

    shape.require_faces("exact geodesic distances")
    if shape.n_vertices > max_vertices:
        raise NRPInputError(
            f"exact geodesics on '{shape.name}' ({shape.n_vertices} vertices) would be very slow "
            f"(limit {max_vertices}). Fix: use heat_geodesics(shape).distances(...) instead, or "
            "raise max_vertices if you really want the exact values."
        )
    src = check_sources(shape, sources)
    tgt = np.arange(shape.n_vertices, dtype=np.int64) if targets is None else check_sources(shape, targets, "targets")
    empty = np.array([], dtype=np.int64)
    return np.asarray(igl.exact_geodesic(shape.vertices, shape.faces, src, empty, tgt, empty), dtype=np.float64)

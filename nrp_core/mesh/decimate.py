"""A coarser copy of a triangle mesh (quadric-error edge collapses), for work at a bounded vertex count."""

from __future__ import annotations

import igl
import numpy as np

from nrp_core.errors import NRPInputError
from nrp_core.mesh.shape import Shape
from nrp_core.mesh.validate import make_shape


def mean_spacing(shape: Shape) -> float:
    """``sqrt(area / n_vertices)`` in model units: the side of the square each vertex covers."""
    return float(np.sqrt(shape.area / max(shape.n_vertices, 1)))


def decimated(shape: Shape, n_vertices: int, name: str | None = None) -> Shape:
    """``shape`` reduced to about ``n_vertices`` vertices by quadric-error edge collapses
    (libigl's ``qslim``: each collapse places its vertex where the squared distances to the
    original faces' planes are least), every component kept; the shape itself when it has no
    more than ``n_vertices``.

    The result is a new :class:`Shape` whose vertex ids are its own (0..m-1). Collapsing
    never moves a vertex off the surface by more than about one coarse edge, so a point of
    ``shape`` and its closest point on the result are that close.
    """
    n_vertices = int(n_vertices)
    if n_vertices >= shape.n_vertices:
        return shape
    if n_vertices < 4:
        raise NRPInputError(f"cannot decimate '{shape.name}' to {n_vertices} vertices. Fix: ask for at least 4.")
    # a closed triangle mesh has about twice as many faces as vertices
    goal = max(4, int(round(shape.n_faces * n_vertices / shape.n_vertices)))
    out = igl.qslim(np.asarray(shape.vertices, np.float64), np.asarray(shape.faces, np.int64), goal)
    if isinstance(out[0], (bool, np.bool_)):  # older bindings return (success, U, G, J, I)
        out = out[1:]
    v, f = np.asarray(out[0], np.float64), np.asarray(out[1], np.int64)
    if f.shape[0] == 0:
        raise NRPInputError(
            f"decimating '{shape.name}' to {n_vertices} vertices left no faces. "
            "Fix: ask for more vertices or pass the mesh at full resolution."
        )
    return make_shape(v, f, name=name or f"{shape.name}@{v.shape[0]}")

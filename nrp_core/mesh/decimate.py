"""A coarser copy of a triangle mesh (quadric-error edge collapses), for work at a bounded vertex count."""

from __future__ import annotations

import igl
import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from nrp_core.errors import NRPInputError
from nrp_core.mesh.edge_slots import paired_slots
from nrp_core.mesh.frame import canonical_frame, on_grid
from nrp_core.mesh.orientation import same_direction_edges
from nrp_core.mesh.shape import Shape
from nrp_core.mesh.validate import make_shape
from nrp_core.progress import tick

#: Above this many times the goal's faces, shortest-edge collapses (libigl ``decimate``, about
#: 2.5x faster than ``qslim`` per collapse) first bring a mesh down to that many; ``qslim``
#: places the last, shape-defining collapses.
PRE_COLLAPSE_FACTOR = 4
#: ... on meshes above this many faces only (smaller ones take qslim alone, in about a second).
PRE_COLLAPSE_ABOVE_FACES = 150_000


def mean_spacing(shape: Shape) -> float:
    """``sqrt(area / n_vertices)`` in model units: the side of the square each vertex covers."""
    return float(np.sqrt(shape.area / max(shape.n_vertices, 1)))


def decimated(shape: Shape, n_vertices: int, name: str | None = None) -> Shape:
    """``shape`` reduced to about ``n_vertices`` vertices by quadric-error edge collapses
    (libigl's ``qslim``: each collapse places its vertex where the squared distances to the
    original faces' planes are least), after shortest-edge collapses down to
    :data:`PRE_COLLAPSE_FACTOR` times the goal on large reductions of large meshes
    (:data:`PRE_COLLAPSE_ABOVE_FACES`); every component kept; the
    shape itself when it has no more than ``n_vertices``.

    The collapses run in the surface's canonical frame
    (:func:`nrp_core.mesh.frame.canonical_frame`), so a rotated, moved or rescaled copy of
    ``shape`` decimates to the same vertices, rotated, moved and rescaled alike (up to
    rounding). The result is a new :class:`Shape` whose vertex ids are its own (0..m-1). Collapsing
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
    # collapse in the surface's own frame: the greedy order then does not depend on placement or units
    centre, axes, unit = canonical_frame(np.asarray(shape.vertices, np.float64), shape.faces)
    V = on_grid((np.asarray(shape.vertices, np.float64) - centre) @ axes / unit)
    tick(detail="checking faces")
    # libigl's collapses need a manifold mesh: they run without the faces at fault, and are never
    # handed a mesh they would refuse part-way
    F = manifold_faces(shape.faces)
    if F.shape[0] > max(PRE_COLLAPSE_FACTOR * goal, PRE_COLLAPSE_ABOVE_FACES):  # cheap collapses do the bulk
        tick(detail="collapsing short edges")
        V, F = _collapsed(igl.decimate, V, F, PRE_COLLAPSE_FACTOR * goal)
    tick(detail="collapsing edges")
    v, f = _collapsed(igl.qslim, V, F, goal) if F.shape[0] else (V, F)
    v = v @ axes.T * unit + centre
    if f.shape[0] == 0:
        raise NRPInputError(
            f"decimating '{shape.name}' to {n_vertices} vertices left no faces (the mesh has "
            f"{shape.n_faces} faces; its edges or vertices are not manifold). Fix: clean the mesh "
            "(Blender: Mesh > Clean Up > Merge by Distance, then Select > Select All by Trait > Non Manifold "
            "and delete those faces), or match at full resolution (resolution='full', --resolution full)."
        )
    return make_shape(v, f, name=name or f"{shape.name}@{v.shape[0]}")


def _collapsed(collapse, V: np.ndarray, F: np.ndarray, goal: int) -> tuple[np.ndarray, np.ndarray]:
    """libigl's ``collapse`` (``igl.qslim`` or ``igl.decimate``) of ``(V (n, 3), F (m, 3))`` to
    ``goal`` faces: ``(v, f)``, no faces on failure."""
    out = collapse(V, F, goal)
    if isinstance(out[0], (bool, np.bool_)):  # older bindings return (success, U, G, J, I)
        out = out[1:]
    return np.asarray(out[0], np.float64), np.asarray(out[1], np.int64).reshape(-1, 3)


def manifold_faces(faces: np.ndarray, passes: int = 3) -> np.ndarray:
    """``faces (m, 3)`` without those on an edge shared by three or more faces, on an edge two
    faces run along in the same direction (a patch that cannot be oriented), or at a vertex
    whose faces do not form one fan (removing faces can make new ones, so up to ``passes``
    rounds): ``(m', 3) int64``. The holes left are a few triangles wide, which a coarse copy
    does not see."""
    F = np.asarray(faces, np.int64)
    for _ in range(passes):
        n = int(F.max()) + 1
        e = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
        _, inverse, counts = np.unique(e[:, 0] * n + e[:, 1], return_inverse=True, return_counts=True)
        bad = (counts[inverse] > 2).reshape(3, -1).any(axis=0)
        bad |= same_direction_edges(F, n)  # unoriented patches: collapses assume an oriented surface
        bad |= pinched_vertices(F[~bad], n)[F].any(axis=1)
        if not bad.any():
            break
        F = F[~bad]
    return F


def pinched_vertices(faces: np.ndarray, n: int) -> np.ndarray:
    """``(n,) bool``: the vertices whose faces do not form one fan (face corners at a vertex
    joined across the edges at that vertex that exactly two faces share, more than one group).
    ``faces (m, 3) int64`` with no edge of three or more faces; unused vertices are False."""
    F = np.asarray(faces, np.int64)
    m = len(F)
    if m == 0:
        return np.zeros(n, dtype=bool)
    s1, s2 = paired_slots(F, n)  # the two slots of each shared edge
    f1, k1, f2, k2 = s1 % m, s1 // m, s2 % m, s2 // m
    c1a, c1b = 3 * f1 + k1, 3 * f1 + (k1 + 1) % 3  # corners of the edge's ends in each face
    c2a, c2b = 3 * f2 + k2, 3 * f2 + (k2 + 1) % 3
    aligned = F[f1, k1] == F[f2, k2]
    rows = np.concatenate([c1a, c1b])
    cols = np.concatenate([np.where(aligned, c2a, c2b), np.where(aligned, c2b, c2a)])
    graph = sp.coo_matrix((np.ones(rows.size, np.int8), (rows, cols)), shape=(3 * m, 3 * m))
    _, group = connected_components(graph, directed=False)
    vertex = F.reshape(-1)
    pairs = np.unique(vertex * (3 * m) + group)  # distinct (vertex, group)
    return np.bincount(pairs // (3 * m), minlength=n)[:n] > 1

"""A target made of several meshes, as one :class:`Shape` (a *scene*).

Each mesh keeps its own internal vertices; meshes are translated apart (internally
only) so Euclidean SHOT supports never mix two meshes and no vertex of one mesh can be
merged with a vertex of another. Translation changes neither geodesics nor SHOT.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nrp_core.errors import NRPInputError
from nrp_core.limits import require_min_vertices
from nrp_core.mesh import make_shape
from nrp_core.mesh.shape import Shape


@dataclass
class Scene:
    """``shape``: the combined Shape (internal ids = concatenation of the meshes' internal ids);
    ``mesh_of``: ``(n,) int64`` which input mesh each scene vertex comes from;
    ``local``: ``(n,) int64`` the vertex's internal id in its own mesh;
    ``meshes``: the input Shapes; ``offsets``: ``(len(meshes)+1,) int64`` vertex offsets."""

    shape: Shape
    mesh_of: np.ndarray
    local: np.ndarray
    meshes: list
    offsets: np.ndarray

    def to_original(self, scene_vertex: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(mesh index, original vertex id in that mesh)`` per scene vertex (-1, -1 for -1)."""
        sv = np.asarray(scene_vertex, dtype=np.int64)
        ok = sv >= 0
        mesh = np.full(sv.shape, -1, dtype=np.int64)
        orig = np.full(sv.shape, -1, dtype=np.int64)
        s = sv[ok]
        mesh[ok] = self.mesh_of[s]
        loc = self.local[s]
        out = np.empty(s.size, dtype=np.int64)
        for mi in np.unique(mesh[ok]):
            sel = mesh[ok] == mi
            out[sel] = self.meshes[mi].internal_to_original[loc[sel]]
        orig[ok] = out
        return mesh, orig


def scene_meshes(target) -> list[Shape]:
    """The meshes of a target (one Shape or a non-empty list of Shapes), each checked to be
    a triangle mesh large enough to search; an :class:`NRPInputError` naming the fix otherwise."""
    meshes = [target] if isinstance(target, Shape) else list(target) if target is not None else []
    if not meshes or not all(isinstance(m, Shape) for m in meshes):
        raise NRPInputError(
            "the target must be a Shape or a non-empty list of Shapes. Fix: load meshes with nrp_core.mesh.load_shape."
        )
    for m in meshes:
        m.require_faces("finding parts")
        require_min_vertices(m, "finding parts in it")
    return meshes


def build_scene(target) -> Scene:
    """A :class:`Scene` from one Shape (used as is) or a non-empty list of Shapes."""
    meshes = scene_meshes(target)
    sizes = np.array([m.n_vertices for m in meshes], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    mesh_of = np.repeat(np.arange(len(meshes), dtype=np.int64), sizes)
    local = np.arange(int(offsets[-1]), dtype=np.int64) - offsets[mesh_of]
    if len(meshes) == 1:
        return Scene(meshes[0], mesh_of, local, meshes, offsets)
    gap = 0.1 * max(m.bbox_diagonal for m in meshes)
    verts, faces, shift = [], [], 0.0
    for m, off in zip(meshes, offsets[:-1]):
        v = m.vertices
        verts.append(v + np.array([shift - v[:, 0].min(), 0.0, 0.0]))
        shift += float(v[:, 0].max() - v[:, 0].min()) + gap
        faces.append(m.faces + off)
    shape = make_shape(np.concatenate(verts), np.concatenate(faces), name="scene")
    if shape.n_vertices != offsets[-1] or not np.array_equal(shape.internal_to_original, np.arange(offsets[-1])):
        raise NRPInputError(
            "the scene meshes changed when combined (degenerate faces?). Fix: repair each mesh first (nrp info)."
        )
    return Scene(shape, mesh_of, local, meshes, offsets)

"""The :class:`Shape`: a validated triangle mesh plus the map back to the user's vertices.

A Shape is what every nrp method consumes. It is built only by
:func:`nrp_core.mesh.validate.make_shape` (or :func:`nrp_core.mesh.io.load_shape`),
which checks and repairs the input, so methods can rely on:

- ``vertices``: ``(n, 3) float64``, finite, no duplicates;
- ``faces``: ``(m, 3) int64`` triangles with positive area, indices in ``[0, n)``,
  or ``(0, 3)`` for a point cloud;
- ``internal_to_original``: ``(n,) int64``, for each internal vertex one user vertex
  it stands for;
- ``original_to_internal``: ``(n_original,) int64``, for each user vertex its internal
  vertex, or -1 when it was dropped (unreferenced, or part of a degenerate region);
- ``face_corners``: ``(m, 3) int64``, for each triangle the user's flat corner ids
  (polygon corners in input order, i.e. Blender loops), so per-corner data (UVs) can
  be read and written in the user's layout.

Expensive per-shape operators (Laplacian, eigenbasis, descriptors, geodesic solvers)
are computed lazily by the modules that own them and memoised in ``_memo``, a
per-instance dict; nothing is global.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from nrp_core.errors import NRPInputError


def area_weighted_vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit vertex normals ``(n, 3) float64``: sums of incident face normals weighted by area."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # length = 2 * area
    n = np.zeros_like(v)
    for c in range(3):
        n += np.stack([np.bincount(f[:, c], weights=fn[:, d], minlength=len(v)) for d in range(3)], axis=1)
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, norm, out=np.zeros_like(n), where=norm > 0)


@dataclass(eq=False)
class Shape:
    vertices: np.ndarray
    faces: np.ndarray
    internal_to_original: np.ndarray
    original_to_internal: np.ndarray
    name: str = "shape"
    face_corners: np.ndarray | None = None
    warnings: list[str] = field(default_factory=list)
    component_labels: np.ndarray | None = None
    non_manifold_edges: int = 0
    _memo: dict[str, Any] = field(default_factory=dict, repr=False)

    # ------------------------------------------------------------------ sizes
    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])

    @property
    def n_original(self) -> int:
        return int(self.original_to_internal.shape[0])

    @property
    def is_point_cloud(self) -> bool:
        return self.n_faces == 0

    @property
    def is_manifold(self) -> bool:
        return self.non_manifold_edges == 0

    @property
    def n_components(self) -> int:
        if self.component_labels is None or self.component_labels.size == 0:
            return 1
        return int(self.component_labels.max()) + 1

    # --------------------------------------------------------------- geometry
    @property
    def face_areas(self) -> np.ndarray:
        """``(m,) float64`` triangle areas in model units squared."""
        if "face_areas" not in self._memo:
            v = self.vertices
            f = self.faces
            cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
            self._memo["face_areas"] = 0.5 * np.linalg.norm(cross, axis=1)
        return self._memo["face_areas"]

    @property
    def area(self) -> float:
        """Total surface area (model units squared); 0 for a point cloud."""
        return float(self.face_areas.sum()) if self.n_faces else 0.0

    @property
    def sqrt_area(self) -> float:
        """``sqrt(area)``: nrp's unit of length for scale-free parameters."""
        return float(np.sqrt(self.area))

    @property
    def vertex_normals(self) -> np.ndarray:
        """``(n, 3) float64`` unit normals, face normals weighted by area (zero if isolated)."""
        if "vertex_normals" not in self._memo:
            self._memo["vertex_normals"] = area_weighted_vertex_normals(self.vertices, self.faces)
        return self._memo["vertex_normals"]

    @property
    def bbox_diagonal(self) -> float:
        return float(np.linalg.norm(self.vertices.max(0) - self.vertices.min(0)))

    @property
    def edges(self) -> np.ndarray:
        """``(e, 2) int64`` unique undirected edges, ``edges[:, 0] < edges[:, 1]``."""
        if "edges" not in self._memo:
            f = self.faces
            e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
            e.sort(axis=1)
            n = self.n_vertices  # one int64 key per edge sorts far faster than rows
            key = np.unique(e[:, 0].astype(np.int64) * n + e[:, 1])
            self._memo["edges"] = np.stack([key // n, key % n], axis=1)
        return self._memo["edges"]

    @property
    def boundary_edges(self) -> np.ndarray:
        """``(b, 2) int64`` the edges of only one face (the open border), ``[:, 0] < [:, 1]``,
        rows sorted; empty on a closed surface."""
        if "boundary_edges" not in self._memo:
            f = self.faces
            e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
            e.sort(axis=1)
            uniq, counts = np.unique(e, axis=0, return_counts=True)
            self._memo["boundary_edges"] = uniq[counts == 1]
        return self._memo["boundary_edges"]

    @property
    def boundary_mask(self) -> np.ndarray:
        """``(n,) bool``: the vertices on an open border (all False on a closed surface)."""
        on = np.zeros(self.n_vertices, dtype=bool)
        on[self.boundary_edges.ravel()] = True
        return on

    def require_faces(self, method: str) -> None:
        """Raise a clear error when ``method`` needs a surface and this is a point cloud."""
        if self.is_point_cloud:
            raise NRPInputError(
                f"'{self.name}' is a point cloud (no faces), but {method} needs a triangle "
                "surface. Fix: reconstruct a surface first (e.g. Poisson or ball-pivoting "
                "reconstruction in MeshLab or Blender) and pass the mesh."
            )

    # -------------------------------------------------------------- indices
    def vertex_map_to_original(self, target_internal: np.ndarray, target: "Shape") -> np.ndarray:
        """Re-express a map from this shape's internal vertices to ``target``'s.

        ``target_internal``: ``(n_vertices,) int64`` internal target index per internal
        source vertex, -1 for none. Returns ``(n_original,) int64``: for every user
        vertex of this shape, the user vertex index on ``target`` or -1.
        """
        target_internal = np.asarray(target_internal, dtype=np.int64)
        if target_internal.shape != (self.n_vertices,):
            raise ValueError(f"map has shape {target_internal.shape}, expected ({self.n_vertices},)")
        out = np.full(self.n_original, -1, dtype=np.int64)
        keep = self.original_to_internal >= 0
        t = target_internal[self.original_to_internal[keep]]
        out[keep] = np.where(t >= 0, target.internal_to_original[np.maximum(t, 0)], -1)
        return out

    def values_to_original(self, values: np.ndarray, fill: float = np.nan) -> np.ndarray:
        """Per-internal-vertex ``(n, ...)`` values as per-user-vertex ``(n_original, ...)``."""
        values = np.asarray(values)
        out = np.full((self.n_original,) + values.shape[1:], fill, dtype=np.result_type(values, type(fill)))
        keep = self.original_to_internal >= 0
        out[keep] = values[self.original_to_internal[keep]]
        return out

    def original_to_internal_indices(self, original: np.ndarray) -> np.ndarray:
        """User vertex indices ``(k,)`` as internal indices (-1 where dropped or out of range)."""
        original = np.asarray(original, dtype=np.int64)
        out = np.full(original.shape, -1, dtype=np.int64)
        ok = (original >= 0) & (original < self.n_original)
        out[ok] = self.original_to_internal[original[ok]]
        return out

    def summary(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "vertices": self.n_vertices,
            "faces": self.n_faces,
            "original_vertices": self.n_original,
            "area": self.area,
            "components": self.n_components,
            "manifold": self.is_manifold,
            "point_cloud": self.is_point_cloud,
            "warnings": list(self.warnings),
        }

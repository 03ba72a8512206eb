"""Connected components of a :class:`Shape`: their areas, the main one, and sub-shapes.

A sub-shape keeps the parent's user vertex ids: its ``original_to_internal`` has the
parent's ``n_original`` entries (-1 outside the sub-shape), so a map computed on sub-shapes
is expressed in the parent's user ids by :meth:`Shape.vertex_map_to_original` as usual.
"""

from __future__ import annotations

import numpy as np

from nrp_core.mesh.shape import Shape


def component_labels(shape: Shape) -> np.ndarray:
    """``(n,) int64`` connected-component label per internal vertex (all 0 when unknown)."""
    if shape.component_labels is None or shape.component_labels.size != shape.n_vertices:
        return np.zeros(shape.n_vertices, dtype=np.int64)
    return np.asarray(shape.component_labels, dtype=np.int64)


def component_areas(shape: Shape) -> np.ndarray:
    """``(n_components,) float64`` surface area of each component (model units squared)."""
    lab = component_labels(shape)
    n = int(lab.max(initial=0)) + 1
    if shape.is_point_cloud:
        return np.bincount(lab, minlength=n).astype(np.float64)  # vertex counts stand in for areas
    return np.bincount(lab[shape.faces[:, 0]], weights=shape.face_areas, minlength=n)


def main_component(shape: Shape) -> int:
    """Label of the component with the largest area."""
    return int(np.argmax(component_areas(shape)))


def subshape(shape: Shape, keep: np.ndarray, name: str | None = None) -> Shape:
    """The part of ``shape`` on the internal vertices ``keep (n,) bool``, with the faces among them.

    User vertex ids are the parent's (see the module docstring); ``face_corners`` are the
    parent's corner ids of the kept faces; non-manifold edges are recounted.
    """
    keep = np.asarray(keep, dtype=bool)
    new_index = np.cumsum(keep) - 1
    face_rows = keep[shape.faces].all(axis=1)  # (m,) faces whose three corners are kept
    corners = shape.face_corners[face_rows] if shape.face_corners is not None else None
    f = new_index[shape.faces[face_rows]]
    o2i = np.where(shape.original_to_internal >= 0, shape.original_to_internal, 0)
    o2i = np.where((shape.original_to_internal >= 0) & keep[o2i], new_index[o2i], -1)
    nm = 0
    if f.shape[0]:
        e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        nm = int((np.unique(e, axis=0, return_counts=True)[1] > 2).sum())
    lab = component_labels(shape)[keep]
    _, lab = np.unique(lab, return_inverse=True)
    return Shape(
        vertices=np.ascontiguousarray(shape.vertices[keep]),
        faces=np.ascontiguousarray(f.astype(np.int64)),
        internal_to_original=shape.internal_to_original[keep],
        original_to_internal=o2i.astype(np.int64),
        name=name or shape.name,
        face_corners=corners,
        warnings=[],
        component_labels=lab.reshape(-1).astype(np.int64),
        non_manifold_edges=nm,
    )

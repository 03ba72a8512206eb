"""Carry per-vertex data from SOURCE to TARGET through a map TARGET -> SOURCE.

The direction is the one a pull-back needs: for every target vertex the map names
where it lands on the source (``nrp match TARGET SOURCE`` writes it). Everything here
takes and returns arrays on the users' ORIGINAL vertex orders.
"""

from __future__ import annotations

import numpy as np

from nrp_core.errors import NRPInputError
from nrp_core.maps import Map, map_to_internal
from nrp_core.mesh.shape import Shape
from nrp_core.transfer.offsets import carry_offsets
from nrp_core.transfer.surface_points import SurfacePoints, refine_to_surface_points, surface_points_from_corners

PRECISIONS = ("surface", "vertex", "soft")


def internal_map(vertex_map: Map | np.ndarray, source: Shape, target: Shape) -> np.ndarray:
    """``(n_target_internal,) int64`` source internal vertex per target internal vertex (-1 none).

    ``vertex_map`` maps TARGET original vertices to SOURCE original vertices.
    """
    return map_to_internal(
        vertex_map, target, source, "transfer needs the map TARGET -> SOURCE, as 'nrp match TARGET SOURCE' writes it."
    )


def _field_internal(field: np.ndarray, source: Shape) -> np.ndarray:
    field = np.asarray(field)
    if field.ndim == 0 or field.shape[0] != source.n_original:
        raise NRPInputError(
            f"the field has {field.shape[0] if field.ndim else 0} rows but the source '{source.name}' has "
            f"{source.n_original} vertices. Fix: one row per source vertex, in the file's vertex order."
        )
    if field.dtype.kind not in "fiub":
        raise NRPInputError(f"the field has dtype {field.dtype}; transfer needs numbers. Fix: pass a numeric array.")
    return field.astype(np.float64)[source.internal_to_original]


def surface_points_for(
    vertex_map: Map | np.ndarray, source: Shape, target: Shape, *, k: int = 40, precision: str = "surface"
) -> SurfacePoints:
    """The :class:`SurfacePoints` on ``source`` of every target internal vertex.

    With ``precision='surface'`` a map that carries its own surface points (the full
    matcher's elastic step stores them as ``extras['surface_corners']`` / ``['surface_bary']``)
    uses them; other target vertices are refined in the spectral embedding.
    """
    T = internal_map(vertex_map, source, target)
    extras = vertex_map.extras if isinstance(vertex_map, Map) else {}
    if precision != "vertex" and "surface_corners" in extras and "surface_bary" in extras:
        own, found = surface_points_from_corners(source, target, extras["surface_corners"], extras["surface_bary"])
        found &= T >= 0
        if found.all():
            return own
        refined = refine_to_surface_points(source, target, T, k=k, embedding="auto")
        face = np.where(found, own.face, refined.face)
        return SurfacePoints(face, np.where(found[:, None], own.bary, refined.bary))
    return refine_to_surface_points(source, target, T, k=k, embedding="vertex" if precision == "vertex" else "auto")


def transfer_field(
    vertex_map: Map | np.ndarray,
    source: Shape,
    target: Shape,
    field: np.ndarray,
    *,
    precision: str = "surface",
    offsets: bool = False,
    scale_by_size: bool = False,
    k: int = 40,
    points: SurfacePoints | None = None,
) -> np.ndarray:
    """Per-vertex ``field`` ``(n_source_original, ...)`` carried to the target: ``(n_target_original, ...)``.

    ``precision``: ``surface`` (interpolated at surface points, smooth; default),
    ``vertex`` (value of the matched vertex) or ``soft`` (blend of the map's top-k
    candidates by their probabilities; needs ``topk_index``/``topk_prob``).
    ``offsets=True`` treats ``field`` ``(n, 3)`` as displacements (a sculpted edit, a
    shape key minus its basis) and re-orients them in the target's local frames,
    ``scale_by_size`` also scales them by the local size ratio. NaN where the target
    vertex has no counterpart. Values are float64.
    """
    if precision not in PRECISIONS:
        raise NRPInputError(f"unknown precision '{precision}'. Fix: use one of {', '.join(PRECISIONS)}.")
    values = np.asarray(field)
    if precision == "soft":
        if not isinstance(vertex_map, Map) or vertex_map.topk_index is None:
            raise NRPInputError(
                "soft transfer needs a map with top-k candidates (topk_index/topk_prob). "
                "Fix: use a map from 'nrp predict', or precision 'surface'."
            )
        if offsets:
            raise NRPInputError("soft transfer of offsets is not supported. Fix: use precision 'surface' for edits.")
        internal_map(vertex_map, source, target)  # validates sizes
        if values.shape[0] != source.n_original:
            _field_internal(values, source)
        idx, prob = vertex_map.topk_index, vertex_map.topk_prob.astype(np.float64)
        flat = values.reshape(len(values), -1).astype(np.float64)
        okc = idx >= 0
        w = np.where(okc, prob, 0.0)
        tot = w.sum(1, keepdims=True)
        blended = np.einsum("nk,nkd->nd", w, flat[np.maximum(idx, 0)]) / np.where(tot > 0, tot, 1.0)
        blended[tot[:, 0] <= 0] = np.nan
        return blended.reshape((len(idx),) + values.shape[1:])
    f_int = _field_internal(values, source)
    if points is None:
        points = surface_points_for(vertex_map, source, target, k=k, precision=precision)
    if offsets:
        if f_int.ndim != 2 or f_int.shape[1] != 3:
            raise NRPInputError(
                f"offsets must be (n, 3) displacements, got shape {values.shape}. Fix: pass xyz offsets per vertex."
            )
        out_int = carry_offsets(source, target, points, f_int, scale_by_size=scale_by_size)
    else:
        out_int = points.interpolate(source.faces, f_int)
    return target.values_to_original(out_int)

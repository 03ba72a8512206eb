"""One-to-many transfer: a field on a query part carried to every part the multi-part search found."""

from __future__ import annotations

import numpy as np

from nrp_core.errors import NRPInputError
from nrp_core.maps import inverse_vertex_map
from nrp_core.mesh.shape import Shape
from nrp_core.transfer.fields import transfer_field


def part_pull_back_maps(parts, n_targets_original: list[int]) -> list[list[tuple[int, np.ndarray]]]:
    """Per target mesh, ``[(part k, map (n_target_original,) int64), ...]``: each part's
    pull-back map (query ORIGINAL vertex per target vertex, -1 outside the part). When the
    result labels whole parts (``parts.labels``/``parts.inverse`` over all target vertices)
    the map covers the part's whole region; else it inverts ``parts.maps[k]`` (where two
    query vertices hit one target vertex, the more confident one wins).
    ``parts``: a :class:`nrp_core.parts.PartsResult`."""
    out: list[list[tuple[int, np.ndarray]]] = [[] for _ in n_targets_original]
    whole = getattr(parts, "labels", np.zeros(0)).size == sum(n_targets_original) > 0
    for k in range(parts.maps.shape[0]):
        ti = int(parts.target_index[k])
        if not 0 <= ti < len(n_targets_original):
            raise NRPInputError(
                f"part {k} names target mesh {ti}, but {len(n_targets_original)} were given. "
                "Fix: pass the target meshes in the order given to find_parts."
            )
        match = parts.maps[k]
        if match.max(initial=-1) >= n_targets_original[ti]:
            raise NRPInputError(
                f"part {k} maps to vertex {int(match.max())}, beyond target {ti}'s "
                f"{n_targets_original[ti]} vertices. Fix: pass the meshes find_parts searched."
            )
        if whole:
            labels, inverse = parts.mesh_labels(ti)
            inv = np.where(labels == k, inverse, -1)
        else:
            inv, _ = inverse_vertex_map(match, parts.confidence[k], n_targets_original[ti])
        out[ti].append((k, inv))
    return out


def transfer_to_parts(
    parts,
    source: Shape,
    targets: Shape | list[Shape],
    field: np.ndarray,
    *,
    precision: str = "vertex",
    offsets: bool = False,
) -> list[np.ndarray]:
    """``field`` ``(n_source_original, ...)`` on the query (``source``) carried onto every part
    of ``parts`` (a :class:`nrp_core.parts.PartsResult` from ``find_parts(source, targets)``), in
    one call: one array ``(n_target_original, ...)`` per target mesh, NaN outside the parts.

    Parts are carried one at a time, so values never blend across parts; where two parts
    claim a vertex the better-ranked one wins. ``precision`` and ``offsets`` as in
    :func:`~nrp_core.transfer.fields.transfer_field`; ``vertex`` is the default because a
    part's map covers only the vertices it hits (surface refinement works on the whole
    target's eigenbasis).
    """
    targets = [targets] if isinstance(targets, Shape) else list(targets)
    values = np.asarray(field)
    outs = [np.full((t.n_original,) + values.shape[1:], np.nan) for t in targets]
    per_target = part_pull_back_maps(parts, [t.n_original for t in targets])
    for ti, items in enumerate(per_target):
        for _, inv in sorted(items, key=lambda kv: -kv[0]):  # worse parts first: better ones overwrite
            if not (inv >= 0).any():
                continue
            got = transfer_field(inv, source, targets[ti], values, precision=precision, offsets=offsets)
            hit = inv >= 0
            outs[ti][hit] = got[hit]
    return outs

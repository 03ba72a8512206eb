"""Match: every selected mesh is matched onto the active one (the reference).

read (main thread) -> :class:`MatchData`; compute (worker thread or child process) ->
:func:`nrp_core.scene_calls.match_onto`'s dict; apply (main thread) -> the ``nrp_*``
attributes on every source and on the reference.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from nrp_core.errors import NRPInputError
from nrp_core.fmaps.full.quality import low_quality_warning, quality_of
from nrp_core.modes import MATCH_MODES
from nrp_core.scene_calls import match_onto, reference_side

from .. import colors
from ..mesh_io import MeshArrays
from .base import Summary, Task
from .common import active_and_others, mesh_tuple, notes_of, read_meshes, selection_problem, write_results
from .core_call import CacheChoice, CoreCall, core_call


@dataclass
class MatchData:
    """What Match reads: the reference (the active mesh) and the sources (the others, by name),
    each :class:`~nrp_addon.mesh_io.MeshArrays` (world vertices (n, 3) float64, triangles (m, 3)
    int64); the mode (one of :data:`nrp_core.modes.MATCH_MODES`), the cache, the reading's notes."""

    reference: MeshArrays
    sources: list[MeshArrays]
    mode: str
    cache: CacheChoice | None
    notes: list[str]


class MatchTask(Task):
    """The active mesh is the reference; every other selected mesh is matched onto it."""

    label = "Match"
    method = "match"
    HINT = "select the mesh(es) to match, then Shift-click the reference mesh so it is active"
    SELECTION = {"need_active": True, "min_count": 2}

    def __init__(self, mode: str = "auto", cache: CacheChoice | None = None) -> None:
        if mode not in MATCH_MODES:
            raise NRPInputError(f"unknown mode '{mode}'. Fix: use 'auto', 'full', 'partial' or 'partial2partial'.")
        self.mode, self.cache = mode, cache

    @classmethod
    def poll_problem(cls, context) -> str | None:
        return selection_problem(context, what=cls.HINT, **cls.SELECTION)

    def read(self, context) -> MatchData:
        active, others = active_and_others(context, what=self.HINT, **self.SELECTION)
        arrays = read_meshes(context, [active] + others, "match")
        return MatchData(arrays[0], arrays[1:], self.mode, self.cache, notes_of(arrays))

    def core_call(self, data: MatchData) -> CoreCall:
        """:func:`nrp_core.scene_calls.match_onto`: ``maps`` ({source name: Map}), ``reference_colors``
        ((n_ref, 4) float32), ``reference_side`` (dict of (n_ref,) arrays) and ``seconds``."""
        return core_call(
            match_onto,
            {
                "reference": mesh_tuple(data.reference),
                "sources": [mesh_tuple(m) for m in data.sources],
                "mode": data.mode,
            },
            data.cache,
        )

    def vertex_counts(self, data: MatchData) -> list[int]:
        return [data.reference.n_vertices] + [s.n_vertices for s in data.sources]

    def apply(self, context, data: MatchData, result: dict[str, Any]) -> Summary:
        """Each source gets its map onto the reference (colours pulled from the reference's
        palette); the reference gets the inverse of the first source's map (grey: no partner)."""
        ref = data.reference
        notes = list(data.notes)
        ref_color = result.get("reference_colors")  # computed with the match, off the main thread
        if ref_color is None:
            ref_color = colors.region_colors(ref.vertices, ref.triangles)
        per_object: dict[str, dict[str, Any]] = {}
        fractions, confs, qualities = [], [], []
        first = None
        for name, m in result["maps"].items():
            match = np.asarray(m.target, dtype=np.int64)
            conf = np.asarray(m.confidence, dtype=np.float32)
            used = (m.meta or {}).get("mode", data.mode)
            per_object[name] = dict(
                color=colors.pull_colors(ref_color, match),
                match=match,
                confidence=conf,
                part=np.where(match >= 0, 0, -1),
                partner=ref.name,
                method=f"match ({used})" if used == data.mode else f"match ({data.mode}: {used})",
            )
            fractions.append(m.matched_fraction)
            confs.append(m.mean_confidence)
            q = quality_of(m.meta)
            if q is not None:
                qualities.append(q)
            low = low_quality_warning(m.meta, name)
            if low:
                notes.append(low)
            if (m.meta or {}).get("proxy_vertices"):  # a large pair was matched on decimated proxies
                notes.append(f"'{name}': {m.meta['resolution']}")
            first = first or name
        side = result.get("reference_side") or reference_side(result["maps"][first], ref.n_vertices, ref.triangles)
        inv = side["inverse"]
        per_object[ref.name] = dict(
            color=colors.pull_colors(ref_color, np.where(inv >= 0, np.arange(ref.n_vertices), -1)),
            match=inv,
            confidence=side["confidence"],
            part=side["part"],
            partner=first,
        )  # grey: no partner
        written = write_results(context, per_object, self.method)
        return Summary(
            seconds=result["seconds"],
            matched_fraction=float(np.mean(fractions)),
            mean_confidence=float(np.mean(confs)),
            objects=len(per_object),
            quality=min(qualities) if qualities else -1.0,
            message=f"matched {len(data.sources)} mesh(es) to '{ref.name}'",
            notes=notes,
            written=written,
        )

"""Find Parts: copies of the active mesh (the query part) in the other selected meshes.

read (main thread) -> :class:`PartsData`; compute (worker thread or child process) ->
:func:`nrp_core.scene_calls.find_parts_in`'s dict; apply (main thread) -> the ``nrp_*``
attributes on every target (one ``nrp_part`` label per part found) and on the query.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from nrp_core.scene_calls import find_parts_in

from .. import colors
from ..mesh_io import MeshArrays
from .base import Summary, Task
from .common import active_and_others, mesh_tuple, notes_of, read_meshes, selection_problem, write_results
from .core_call import CacheChoice, CoreCall, core_call


@dataclass
class PartsData:
    """What Find Parts reads: the query (the active mesh) and the targets (the others, by name,
    searched as one scene), each :class:`~nrp_addon.mesh_io.MeshArrays`; ``k`` parts to find
    (0: automatic), the cache, the reading's notes."""

    query: MeshArrays
    targets: list[MeshArrays]
    k: int
    cache: CacheChoice | None
    notes: list[str]


class FindPartsTask(Task):
    """The active mesh is the query part; the other selected meshes are searched for copies of it.

    The result (:func:`nrp_core.scene_calls.find_parts_in`) holds, best part first: ``maps``
    (K, n_query) int64 target vertex per query vertex (-1 none, in the numbering of target
    ``target_index[k]``), ``target_index`` (K,) int64, ``confidence`` (K, n_query) float32 in
    [0, 1], ``scores`` (K,), ``query_colors`` (n_query, 4) float32, per target ``labels`` and
    ``inverse`` ((n_target,) int64: part and query vertex of each target vertex, -1 none) and
    ``seconds``.
    """

    label = "Find Parts"
    method = "parts"
    HINT = "select the target mesh(es), then Shift-click the query part so it is active"
    SELECTION = {"need_active": True, "min_count": 2}

    def __init__(self, k: int = 0, cache: CacheChoice | None = None) -> None:
        self.k, self.cache = int(k), cache

    @classmethod
    def poll_problem(cls, context) -> str | None:
        return selection_problem(context, what=cls.HINT, **cls.SELECTION)

    def read(self, context) -> PartsData:
        active, others = active_and_others(context, what=self.HINT, **self.SELECTION)
        arrays = read_meshes(context, [active] + others, "parts")
        return PartsData(arrays[0], arrays[1:], self.k, self.cache, notes_of(arrays))

    def core_call(self, data: PartsData) -> CoreCall:
        return core_call(
            find_parts_in,
            {"query": mesh_tuple(data.query), "targets": [mesh_tuple(t) for t in data.targets], "k": data.k},
            data.cache,
        )

    def vertex_counts(self, data: PartsData) -> list[int]:
        return [data.query.n_vertices] + [t.n_vertices for t in data.targets]

    def apply(self, context, data: PartsData, result: dict[str, Any]) -> Summary:
        """Every target vertex in a found part's whole region gets that part's label, its query
        vertex as match and that vertex's confidence and colour (the better part wins where two
        regions meet); the query gets its map onto the best part."""
        query, targets = data.query, data.targets
        qc = result.get("query_colors")  # computed with the search, off the main thread
        if qc is None:
            qc = colors.region_colors(query.vertices, query.triangles)
        maps, tidx, pconf = result["maps"], result["target_index"], result["confidence"]
        per_object: dict[str, dict[str, Any]] = {}
        for ti, tgt in enumerate(targets):
            part = np.asarray(result["labels"][ti], np.int64)
            match = np.asarray(result["inverse"][ti], np.int64)
            inside = np.flatnonzero(part >= 0)
            conf = np.zeros(tgt.n_vertices, np.float32)
            conf[inside] = pconf[part[inside], match[inside]]
            col = np.tile(colors.UNMATCHED, (tgt.n_vertices, 1))
            col[inside] = qc[match[inside]]
            per_object[tgt.name] = dict(color=col, match=match, confidence=conf, part=part, partner=query.name)
        if maps.shape[0]:
            qm, qconf = maps[0], pconf[0]
            partner = targets[int(tidx[0])].name
        else:
            qm, qconf, partner = np.full(query.n_vertices, -1, np.int64), np.zeros(query.n_vertices, np.float32), ""
        per_object[query.name] = dict(
            color=np.where((qm >= 0)[:, None], qc, colors.UNMATCHED),
            match=qm,
            confidence=np.where(qm >= 0, qconf, 0),
            part=np.where(qm >= 0, 0, -1),
            partner=partner,
        )
        written = write_results(context, per_object, self.method)
        ok = qm >= 0
        return Summary(
            seconds=result["seconds"],
            matched_fraction=float(ok.mean()),
            mean_confidence=float(qconf[ok].mean()) if ok.any() else 0.0,
            objects=len(per_object),
            message=f"found {maps.shape[0]} part(s) like '{query.name}'",
            notes=list(data.notes) + list(result.get("notes", [])),
            written=written,
        )

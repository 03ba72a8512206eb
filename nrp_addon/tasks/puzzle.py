"""Solve Puzzle: all selected meshes are pieces of one puzzle.

read (main thread) -> :class:`PuzzleData`; compute (worker thread or child process) ->
:func:`nrp_core.scene_calls.solve_puzzle_of`'s dict; apply (main thread) -> the ``nrp_*``
attributes on every piece (``nrp_part``: the global label of each vertex).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from nrp_core.scene_calls import solve_puzzle_of

from .. import colors
from ..mesh_io import MeshArrays
from .base import Summary, Task
from .common import active_and_others, mesh_tuple, notes_of, read_meshes, selection_problem, write_results
from .core_call import CacheChoice, CoreCall, core_call


@dataclass
class PuzzleData:
    """What Solve Puzzle reads: the pieces (every selected mesh, by name) as
    :class:`~nrp_addon.mesh_io.MeshArrays`, the cache, the reading's notes."""

    pieces: list[MeshArrays]
    cache: CacheChoice | None
    notes: list[str]


class SolvePuzzleTask(Task):
    """All selected meshes are pieces of one puzzle.

    The result (:func:`nrp_core.scene_calls.solve_puzzle_of`): ``labels``, one (n_i,) int64
    global label array per piece (-1 none); ``pairs``, {(i, j): Map piece i -> piece j};
    ``seconds``.
    """

    label = "Solve Puzzle"
    method = "puzzle"
    HINT = "select all the pieces (at least two meshes)"
    SELECTION = {"need_active": False, "min_count": 2}

    def __init__(self, cache: CacheChoice | None = None) -> None:
        self.cache = cache

    @classmethod
    def poll_problem(cls, context) -> str | None:
        return selection_problem(context, what=cls.HINT, **cls.SELECTION)

    def read(self, context) -> PuzzleData:
        active_and_others(context, what=self.HINT, **self.SELECTION)  # raises what to fix
        pieces = read_meshes(context, sorted(context.selected_objects, key=lambda o: o.name), "puzzle")
        return PuzzleData(pieces, self.cache, notes_of(pieces))

    def core_call(self, data: PuzzleData) -> CoreCall:
        return core_call(solve_puzzle_of, {"pieces": [mesh_tuple(p) for p in data.pieces]}, data.cache)

    def vertex_counts(self, data: PuzzleData) -> list[int]:
        return [p.n_vertices for p in data.pieces]

    def apply(self, context, data: PuzzleData, result: dict[str, Any]) -> Summary:
        """Each piece gets its labels (coloured by label) and its map onto the piece it overlaps most."""
        pieces = data.pieces
        per_object: dict[str, dict[str, Any]] = {}
        matched = []
        for i, p in enumerate(pieces):
            labels = result["labels"][i]
            match = np.full(p.n_vertices, -1, np.int64)
            conf = np.zeros(p.n_vertices, np.float32)
            partner = ""
            best = -1.0
            for (a, b), m in result["pairs"].items():
                if a == i and m.matched_fraction > best:
                    best, partner = m.matched_fraction, pieces[b].name
                    match, conf = np.asarray(m.target, np.int64), np.asarray(m.confidence, np.float32)
            per_object[p.name] = dict(
                color=colors.label_colors(labels), match=match, confidence=conf, part=labels, partner=partner
            )
            matched.append(float((labels >= 0).mean()))
        written = write_results(context, per_object, self.method)
        return Summary(
            seconds=result["seconds"],
            matched_fraction=float(np.mean(matched)),
            mean_confidence=float(np.mean([np.mean(r["confidence"]) for r in per_object.values()])),
            objects=len(per_object),
            message=f"solved a puzzle of {len(pieces)} pieces",
            notes=list(data.notes) + ([result["resolution"]] if "proxies" in result.get("resolution", "") else []),
            written=written,
        )

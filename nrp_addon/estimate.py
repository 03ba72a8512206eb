"""How long a run will take, said before it starts (no bpy).

Above :data:`SHOW_ABOVE` vertices the status line says so before the job starts, e.g.
``NRP Match: about 40 s for 2 meshes of 80k vertices (Esc cancels)``.

The model is a power law per method, fitted on measured end-to-end timings of
nrp_core with a cold cache (see :data:`MEASURED`): a full match of a FAUST_r pair
remeshed to 5k, 20k, 50k and 80k vertices. Find Parts and Solve Puzzle use the
figures of their benchmarks (``benchmarks/results/parts_*.json``, ``puzzle_faust.json``).
Machines differ by a factor of two or more, and a mesh's first run also fills the
cache, so the figure is a rough "about", never a promise.
"""

from __future__ import annotations

import math
from typing import Sequence

#: Below this many vertices (the largest mesh of the run) no estimate is shown.
SHOW_ABOVE = 20_000

#: Measured seconds of ``match_shapes(mode="full")`` for a pair of meshes of about the
#: given vertex count each (FAUST_r tr_reg_002 -> 007, remeshed; cold cache; the
#: 2-core development machine, shared). 5k and 50k: benchmarks/results/pairwise_large.json.
MEASURED = {"match": {5_000: 4.1, 50_000: 29.8}}

#: ``seconds = scale * (n / 10_000) ** power`` per pair (match, puzzle) or per scene (parts)
_MODEL = {
    # fitted on MEASURED["match"] (least squares in log-log)
    "match": (7.6, 0.86),
    # parts: ~22-24 s for a 0.5k query in scenes of 50k-60k vertices (parts_faust, parts_speed60k)
    "parts": (4.5, 1.0),
    # puzzle: ~7 s per pair of ~3k-vertex pieces (puzzle_faust: 3 pieces, 3 pairs, ~21 s)
    "puzzle": (19.0, 0.86),
}


def estimate_seconds(method: str, vertex_counts: Sequence[int]) -> float | None:
    """Rough seconds for ``method`` on meshes of ``vertex_counts``, or None when unknown.

    ``vertex_counts``: match -- the reference first, then each mesh matched onto it;
    parts -- the query first, then the meshes searched; puzzle -- every piece.
    """
    counts = [max(int(c), 0) for c in vertex_counts]
    if method not in _MODEL or not counts:
        return None
    scale, power = _MODEL[method]

    def f(n: float) -> float:
        return scale * (max(n, 1.0) / 10_000) ** power

    if method == "match":
        if len(counts) < 2:
            return None
        ref = counts[0]
        return float(sum(f((ref + n) / 2) for n in counts[1:]))
    if method == "parts":
        return float(f(sum(counts[1:]) + counts[0]))
    # puzzle: every pair of pieces is matched
    p = len(counts)
    if p < 2:
        return None
    return float(sum(f((counts[i] + counts[j]) / 2) for i in range(p) for j in range(i + 1, p)))


def format_seconds(seconds: float) -> str:
    """``about 40 s`` / ``about 3 min`` / ``about 1.5 h``."""
    if seconds < 10:
        return f"about {max(1, round(seconds))} s"
    if seconds < 90:
        return f"about {int(5 * round(seconds / 5))} s"
    if seconds < 3600:
        return f"about {max(2, round(seconds / 60))} min"
    return f"about {seconds / 3600:.1f} h"


def _k(n: int) -> str:
    return f"{n / 1000:.0f}k" if n >= 10_000 else f"{n / 1000:.1f}k"


def describe(method: str, vertex_counts: Sequence[int], threshold: int = SHOW_ABOVE) -> str | None:
    """``"about 40 s for 2 meshes of 80k vertices"``, or None at or below ``threshold``."""
    counts = [int(c) for c in vertex_counts]
    if not counts or max(counts) <= threshold:
        return None
    sec = estimate_seconds(method, counts)
    if sec is None:
        return None
    lo, hi = min(counts), max(counts)
    size = _k(hi) if _k(lo) == _k(hi) else f"{_k(lo)}-{_k(hi)}"
    return f"{format_seconds(sec)} for {len(counts)} meshes of {size} vertices"


def task_vertex_counts(task) -> tuple[str, list[int]] | None:
    """``(method, vertex counts)`` of an add-on task (:mod:`.tasks`), duck-typed; None if unknown."""
    method = getattr(task, "method", None)
    try:
        if method == "match":
            return method, [task.reference.n_vertices] + [s.n_vertices for s in task.sources]
        if method == "parts":
            return method, [task.query.n_vertices] + [t.n_vertices for t in task.targets]
        if method == "puzzle":
            return method, [p.n_vertices for p in task.pieces]
    except AttributeError:
        return None
    return None


def status_phrase(task, threshold: int = SHOW_ABOVE) -> str:
    """What the status line says as a job starts: the estimate above ``threshold``, else ``starting``."""
    got = task_vertex_counts(task)
    text = describe(*got, threshold=threshold) if got else None
    return text or "starting"

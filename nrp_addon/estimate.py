"""How long a run will take, said before it starts (no bpy).

Above :data:`SHOW_ABOVE` vertices the status line says so before the job starts, e.g.
``NRP Match: about 40 s for 2 meshes of 80k vertices (Esc cancels)``.

The match model interpolates measured end-to-end timings of ``match_shapes(mode="full")``
with a cold cache (:data:`MEASURED`) in log-log space, per pair of meshes; Find Parts
and Solve Puzzle scale the figures of their benchmarks (``benchmarks/results/parts_*.json``,
``puzzle_faust.json``) with the same growth. Machines differ widely, and a mesh's first
run also fills the cache, so the figure is a rough "about", never a promise.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from nrp_core.modes import PROXY_ABOVE_VERTICES

#: Below this many vertices (the largest mesh of the run) no estimate is shown.
SHOW_ABOVE = 20_000

#: Measured seconds of ``match_shapes(mode="full")`` for a pair of meshes of about the
#: given vertex count each: FAUST_r tr_reg_002 -> 007, remeshed by benchmarks/pairwise_large.py's
#: ``remesh`` (subdivided, decimated), cold cache, on a 2-core machine. "match": matched at
#: full resolution (5k and 50k: benchmarks/results/pairwise_large.json; 20k: one run);
#: "match_proxied": above :data:`PROXIED_ABOVE` vertices, matched on proxies
#: (benchmarks/results/pairwise_scale.json: the median of three 100k pairs, the 1M pair).
MEASURED = {"match": {5_000: 4.1, 20_000: 15.9, 50_000: 29.8}, "match_proxied": {100_000: 18.4, 1_000_000: 82.5}}

#: Pairs with a mesh above this many vertices are matched on proxies.
PROXIED_ABOVE = PROXY_ABOVE_VERTICES

#: Steepest growth (log-log slope) assumed beyond the largest measured mesh.
_MAX_SLOPE = 2.0

#: Find Parts: about 23 s for a 0.5k-vertex query in scenes of 50k-60k vertices
#: (parts_faust, parts_speed60k), taken to grow in proportion to the scene.
_PARTS = (23.0, 55_000)
#: Solve Puzzle: about 7 s per pair of ~3k-vertex pieces (puzzle_faust: 3 pieces, ~21 s).
_PUZZLE_PAIR = (7.0, 3_000)


def _match_curve(n: float, proxied: bool = True) -> float:
    """Seconds of one full match of two meshes of ``n`` vertices each (log-log interpolation of
    the full-resolution figures, or above :data:`PROXIED_ABOVE` of the proxied ones when
    ``proxied``)."""
    pts = sorted(MEASURED["match_proxied" if proxied and n > PROXIED_ABOVE else "match"].items())
    x = np.log([k for k, _ in pts])
    y = np.log([v for _, v in pts])
    ln = math.log(max(n, 1.0))
    if ln <= x[0]:
        slope = (y[1] - y[0]) / (x[1] - x[0])
        return float(math.exp(y[0] + slope * (ln - x[0])))
    if ln >= x[-1]:
        slope = min((y[-1] - y[-2]) / (x[-1] - x[-2]), _MAX_SLOPE)
        return float(math.exp(y[-1] + slope * (ln - x[-1])))
    return float(math.exp(np.interp(ln, x, y)))


def estimate_seconds(method: str, vertex_counts: Sequence[int]) -> float | None:
    """Rough seconds for ``method`` on meshes of ``vertex_counts``, or None when unknown.

    ``vertex_counts``: match -- the reference first, then each mesh matched onto it;
    parts -- the query first, then the meshes searched; puzzle -- every piece.
    """
    counts = [max(int(c), 0) for c in vertex_counts]
    if method == "match" and len(counts) >= 2:
        ref = counts[0]
        return float(sum(_match_curve((ref + n) / 2) for n in counts[1:]))
    if method == "parts" and len(counts) >= 2:
        sec, size = _PARTS
        return float(sec * sum(counts) / size)
    if method == "puzzle" and len(counts) >= 2:  # every pair of pieces is matched
        sec, size = _PUZZLE_PAIR
        p = len(counts)
        return float(
            sum(
                sec * _match_curve((counts[i] + counts[j]) / 2, proxied=False) / _match_curve(size)
                for i in range(p)
                for j in range(i + 1, p)
            )
        )
    return None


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


def status_phrase(method: str, counts: Sequence[int] | None, threshold: int = SHOW_ABOVE) -> str:
    """What the status line says as a job starts: the estimate for ``method`` ("match", "parts",
    "puzzle") on meshes of ``counts`` vertices above ``threshold``, else ``starting`` (also for
    ``counts`` None: a task that is not estimated, see ``Task.vertex_counts``)."""
    text = describe(method, list(counts), threshold=threshold) if counts else None
    return text or "starting"

"""Parameters of :func:`nrp_core.puzzle.solve_puzzle` (:class:`PuzzleParams`, on :mod:`nrp_core.params`).

Lengths are fractions of ``sqrt(area)`` of the piece named; the option ``k`` sets
``k_whole``, the basis size of the pairwise partial maps.
"""

from __future__ import annotations

from dataclasses import dataclass

from nrp_core.modes import MATCH_RESOLUTIONS
from nrp_core.params import Params, documented, param

#: how the pairwise maps are computed
PAIR_METHODS = ("partial2partial", "part_to_whole")


@documented
@dataclass(frozen=True)
class PuzzleParams(Params):
    """Parameters of template-free puzzle solving."""

    MODE = "puzzle"
    FOR = "solve_puzzle"
    BASIS_SIZE = "k_whole"

    cycle_tol: float = param(
        0.08, "round-trip tolerance of a pair's overlap, x sqrt(area) of the piece", lo=0, lo_open=True
    )
    close_radius: float = param(0.05, "closing radius of a pair's overlap, x sqrt(area) of the piece", lo=0)
    min_overlap: float = param(
        0.05,
        "a pair overlaps when the geometric mean of both area fractions reaches this",
        lo=0,
        hi=1,
        lo_open=True,
        hi_open=True,
    )
    min_share: float = param(0.5, "a vertex takes a voted label when the label wins this share of the vote", lo=0, hi=1)
    label_radius: float = param(0.03, "nearest-label fallback radius, x sqrt(area) of the founding piece", lo=0)
    k_whole: int = param(
        60, "basis functions on the whole side of the pairwise partial maps (part_to_whole)", lo=1, integer=True
    )
    n_samples: int = param(
        800, "ZoomOut samples per piece of the pairwise partial maps (part_to_whole)", lo=1, integer=True
    )
    n_outer: int = param(2, "alternations of the pairwise partial maps (part_to_whole)", lo=1, integer=True)
    pair_method: str = param("partial2partial", "how the pairwise maps are computed", choices=PAIR_METHODS)
    min_cycle: float = param(
        0.5,
        "a triangle of links whose best round trip i -> j -> k -> i returns less than this "
        "share of vertices loses its weakest link",
        lo=0,
        hi=1,
    )
    resolution: str = param(
        "auto",
        "auto: when a piece has more than proxy_above vertices, every piece is solved as a decimated "
        "proxy at one spacing and the result lifted to every vertex (nrp_core.puzzle.resolution); "
        "proxy: always so; full: the pieces as they are",
        choices=MATCH_RESOLUTIONS,
    )
    proxy_above: int = param(20000, "a piece above this many vertices makes the puzzle proxied", lo=50, integer=True)
    proxy_vertices: int = param(
        4000, "the common spacing makes the largest piece about this many vertices", lo=50, integer=True
    )

"""Template-free non-rigid puzzles: N >= 2 partial pieces of one deformable object.

API (what ``nrp puzzle`` and the Blender "Solve Puzzle" operator call)::

    from nrp_core.puzzle import solve_puzzle
    res = solve_puzzle(pieces, params=None, progress=cb, cache=None, **options)   # pieces: list[Shape]

``params``: a :class:`PuzzleParams` or a mapping of its fields, ``options`` the same as
keywords (unknown names raise ``NRPInputError``); ``cache``: the per-shape disk cache
(:mod:`nrp_core.cache`). ``progress(fraction in [0, 1], message)`` is called between stages and may raise
:class:`nrp_core.errors.NRPCancelled`. ``res`` is a :class:`PuzzleResult`, all in the pieces'
ORIGINAL vertex indices:

- ``res.pairs``: ``{(i, j): Map}`` piece i -> piece j for every ordered pair that overlaps
  (``Map.target`` int64 (n_i,), -1 outside the overlap; ``Map.confidence`` float32 in [0, 1];
  ``Map.extras['target_region']`` uint8 (n_j,) the overlap on piece j);
- ``res.labels``: list of int64 (n_i,) global label per vertex (-1: none, e.g. extra pieces);
  equal labels on two pieces = corresponding points of the virtual template;
- ``res.confidence``: list of float32 (n_i,) per-vertex confidence of the label;
- ``res.extra``: indices of pieces that overlap nothing (their labels are all -1);
- ``res.overlap (N, N)``: area fraction of piece i found in piece j; ``res.reference``,
  ``res.order``: the piece the template was grown from and the joining order.

Method (see the submodules): every ordered pair is mapped with the part-to-whole partial
functional map of :mod:`nrp_core.fmaps.partial` (Non-Rigid Puzzles' slanted C, region and area
terms, alternating minimisation); the overlap of each pair is the set where the two
directions agree (round trip); mirrored (left/right) maps are detected by an orientation
test and replaced by the inverse of the other direction, or dropped; pieces with no overlap
are flagged ``extra``; a virtual template is grown from the best-connected piece, each next
piece voting for labels through its maps to the pieces already in (thesis scheme), new
surface founding new labels; the output pair maps are read off the labels, hence
cycle-consistent. Parameters and defaults: :class:`nrp_core.puzzle.params.PuzzleParams`.
"""

from nrp_core.puzzle.params import PuzzleParams
from nrp_core.puzzle.result import PuzzleResult
from nrp_core.puzzle.solve import solve_puzzle

__all__ = ["solve_puzzle", "PuzzleResult", "PuzzleParams"]

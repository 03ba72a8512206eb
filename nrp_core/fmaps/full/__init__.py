"""Full-to-full matching: both shapes are complete surfaces of one object.

:func:`match_full` (:mod:`~nrp_core.fmaps.full.pipeline`) runs these stages on unit-area
eigenbases (every weight is scale-free), with :class:`~nrp_core.fmaps.params.FullParams`:

1. set-up (:mod:`~nrp_core.fmaps.full.problem`): eigenbases, WKS descriptors on a common
   energy range, orientation operators, samples;
2. candidates (:mod:`~nrp_core.fmaps.full.candidates`): descriptor solves with the
   orientation-preserving and -reversing term (a map and its mirror), ZoomOut sign seeds,
   SHOT seeds, optionally rigid and geodesic seeds;
3. screening (:mod:`~nrp_core.fmaps.full.screening`): ZoomOut of each candidate on the
   samples, pruning by descriptor residual, orientation/coverage/residual scores;
4. re-orientation (:mod:`~nrp_core.fmaps.full.reorientation`): orientation-reversing
   candidates re-solved from their landmarks under orientation preservation;
5. finalists (:mod:`~nrp_core.fmaps.full.finalists`): the selection score, close runners-up
   with different maps, the full-bandwidth round (chirality, SHOT agreement, elastic
   distortion) and the quality score (:mod:`~nrp_core.fmaps.full.quality`);
6. refinement (:mod:`~nrp_core.fmaps.full.refinement`): ZoomOut to ``k_final`` (two-way by
   default), the full-resolution map, the elastic step and surface points.

Around it: :mod:`~nrp_core.fmaps.full.two_way` (a second opinion, target onto source, for
doubtful maps) and :mod:`~nrp_core.fmaps.full.components` (meshes of several pieces).
"""

from nrp_core.fmaps.full.pipeline import match_full
from nrp_core.fmaps.full.result import FullResult

__all__ = ["match_full", "FullResult"]

""":func:`match_full`: full-to-full functional-map matching, stage by stage.

Set-up (:mod:`~nrp_core.fmaps.full.problem`), candidates
(:mod:`~nrp_core.fmaps.full.candidates`), screening (:mod:`~nrp_core.fmaps.full.screening`),
re-orientation (:mod:`~nrp_core.fmaps.full.reorientation`), finalists
(:mod:`~nrp_core.fmaps.full.finalists`), refinement (:mod:`~nrp_core.fmaps.full.refinement`).
"""

from __future__ import annotations

import time
from typing import Any, Mapping

from nrp_core.fmaps.full.candidates import initial_maps
from nrp_core.fmaps.full.finalists import (
    add_selection_scores,
    best_finalist,
    choice_quality,
    choose_finalists,
    geodesic_finalists,
)
from nrp_core.fmaps.full.problem import FullProblem, set_up
from nrp_core.fmaps.full.refinement import (
    full_resolution_map,
    refine_to_final,
    surface_points,
    use_final_samples,
    uses_elastic,
)
from nrp_core.fmaps.full.reorientation import reoriented_candidates
from nrp_core.fmaps.full.result import FullResult
from nrp_core.fmaps.full.screening import Screening
from nrp_core.fmaps.params import FullParams
from nrp_core.mesh.shape import Shape
from nrp_core.parallel import parallel_map
from nrp_core.progress import reports_progress, stage

#: candidate entries left out of ``meta['candidates']`` (arrays and fits)
_BULKY = ("C", "T_screen", "C_final", "T_full", "elastic")


@reports_progress
def match_full(
    source: Shape,
    target: Shape,
    params: FullParams | Mapping[str, Any] | None = None,
    *,
    progress=None,
    cache=None,
    **options: Any,
) -> FullResult:
    """Full-to-full functional map SOURCE -> TARGET, flip-disambiguated (:class:`FullResult`).

    ``params``: a :class:`~nrp_core.fmaps.params.FullParams`, a mapping of its field names
    or None (defaults); ``options``: field names as keywords, over ``params``. ``cache``: the
    eigenbases' disk cache (:func:`nrp_core.cache.as_disk_cache`; None: ``$NRP_CACHE_DIR`` or
    the per-user cache). ``C`` and the residual are those of the spectral map; ``T`` is the
    elastic step's map when it ran.
    """
    p = FullParams.resolve(params, options)
    t0 = time.perf_counter()
    timings: dict[str, float] = {}

    def lap(name: str) -> None:  # seconds since the previous stage ended
        timings[name] = time.perf_counter() - t0 - sum(timings.values())

    pr = set_up(source, target, p, cache=cache, progress=progress)
    lap("setup")
    initial = initial_maps(pr)
    lap("fm_solve")
    stage(progress, 0.32, 0.52, "ZoomOut: scoring candidates")
    sc = Screening(pr)
    cands = sc.screen(initial)
    lap("screen")
    cands.extend(reoriented_candidates(pr, sc, cands))
    lap("reorient")
    add_selection_scores(cands, pr)
    stage(progress, 0.52, 0.7, "ZoomOut refinement")
    use_final_samples(pr)
    finalists = choose_finalists(cands, pr)
    if pr.geodesic_candidate == "ambiguous" and len(finalists) > 1:  # the coarse scores could not decide
        extra = geodesic_finalists(pr, sc)
        cands.extend(extra)
        finalists.extend(extra)
    for f, C_final in zip(finalists, parallel_map(lambda f: refine_to_final(pr, f["C"]), finalists)):
        f["C_final"] = C_final
    lap("zoomout")
    stage(progress, 0.7, 0.97, "elastic refinement" if uses_elastic(pr) else "full-resolution map")
    best = best_finalist(pr, sc, finalists, progress)
    T, dist = full_resolution_map(pr, best, progress)
    quality = choice_quality(pr, sc, best, finalists, cands)
    surface = (None, None)
    if uses_elastic(pr):
        T = best["elastic"].T
        surface = surface_points(pr, best, progress)
    lap("final")
    timings["total"] = time.perf_counter() - t0
    meta = _meta(pr, initial, cands, finalists, best, timings, quality)
    return FullResult(T, best["C_final"], dist, meta, [(c["w_orient"], c["sign"], c["C"]) for c in cands], *surface)


def _meta(
    pr: FullProblem, initial: list, cands: list[dict], finalists: list[dict], best: dict, timings: dict, quality: dict
) -> dict:
    """``FullResult.meta``: the method, the sizes and weights used, every candidate's scores,
    the finalists' round, the stage timings (seconds) and the quality score."""
    p = pr.params
    return {
        "method": "wks-fmap+orientation+flip-score+zoomout",
        "k_init": pr.ki,
        "k_final": int(best["C_final"].shape[0]),
        "n_samples": p.n_samples,
        "refine": p.refine,
        "elastic": bool(p.elastic),
        "w_dcomm": p.w_dcomm,
        "w_descr": p.w_descr,
        "w_lap": p.w_lap,
        "w_orient": p.w_orient,
        "candidates": [{k: v for k, v in c.items() if k not in _BULKY} for c in cands],
        "n_candidates": len(initial),
        "chirality": [c["chirality"] for c in cands],
        "chosen": {"w_orient": best["w_orient"], "sign": best["sign"]},
        "finalists": [
            {
                "w_orient": f["w_orient"],
                "sign": f["sign"],
                "selection": f["selection"],
                **{k: f[k] for k in ("final_chirality", "final_shot", "final_distortion", "final_score") if k in f},
            }
            for f in finalists
        ],
        "timings": timings,
        "quality": quality,
    }

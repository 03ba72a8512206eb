"""Stage 4 of full matching: the selection score, the finalists, the winner and its quality.

- :func:`add_selection_scores`: ``selection = score - w_residual * (residual / best - 1)
  + w_shot * (shot / best - 1)``; the descriptors cannot tell a map from its (partial)
  mirror, orientation and coverage (``score``) can; among orientation-keeping maps a
  consistently limb-swapped one fits the spectral embedding worse;
- :func:`choose_finalists`: the best candidate and up to ``n_finalists - 1`` runners-up within
  ``finalist_margin`` of its selection whose sample maps share less than
  ``finalist_overlap`` with every finalist's; :func:`geodesic_finalists` adds the
  pose-independent seeds when more than one is left (``geodesic_candidate='ambiguous'``);
- :func:`best_finalist`: with several finalists, each is scored at full bandwidth: local
  chirality + ``w_final_shot`` x SHOT agreement - ``w_final_distortion`` x elastic
  distortion (a half-turn keeps orientation but not SHOT; partial flips and twists stretch);
- :func:`choice_quality`: :func:`nrp_core.fmaps.full.quality.map_quality` of the winner.
"""

from __future__ import annotations

import numpy as np

from nrp_core.fmaps.conversions import fm_to_p2p
from nrp_core.fmaps.full.candidates import geodesic_seeds
from nrp_core.fmaps.full.problem import FullProblem
from nrp_core.fmaps.full.quality import map_quality
from nrp_core.fmaps.full.refinement import full_resolution_map, uses_elastic
from nrp_core.fmaps.full.screening import F32, Screening
from nrp_core.fmaps.shot_seeds import shot_agreement
from nrp_core.fmaps.symmetry_scores import local_chirality, smooth_image
from nrp_core.parallel import parallel_map


def add_selection_scores(cands: list[dict], pr: FullProblem) -> None:
    """Set each candidate's ``selection`` (module docstring)."""
    p = pr.params
    res_min = max(min(c["residual"] for c in cands), 1e-12)
    shot_max = max(max(c["shot_agreement"] for c in cands), 1e-12)
    for c in cands:
        c["selection"] = (
            c["score"]
            - p.w_residual * (c["residual"] / res_min - 1.0)
            + p.w_shot * (c["shot_agreement"] / shot_max - 1.0)
        )


def choose_finalists(cands: list[dict], pr: FullProblem) -> list[dict]:
    """The best candidate by selection and its close runners-up with different maps."""
    p = pr.params
    ranked = sorted(cands, key=lambda c: -c["selection"])
    finalists = [ranked[0]]
    for c in ranked[1:]:  # close runners-up whose maps differ from every finalist's
        if len(finalists) >= p.n_finalists or c["selection"] < ranked[0]["selection"] - p.finalist_margin:
            break
        if all(np.mean(c["T_screen"] == f["T_screen"]) < p.finalist_overlap for f in finalists):
            finalists.append(c)
    return finalists


def geodesic_finalists(pr: FullProblem, sc: Screening) -> list[dict]:
    """The geodesic seeds, pre-screened and scored, as extra finalists (``selection`` None:
    not ranked with the coarse candidates)."""
    seeds = parallel_map(sc.prescreen, [("geodesic", float(i), C_g) for i, C_g in enumerate(geodesic_seeds(pr))])
    out = parallel_map(lambda x: sc.evaluate(*x), seeds)
    for g in out:
        g["selection"] = None
    return out


def final_chirality(pr: FullProblem, sc: Screening, C: np.ndarray) -> float:
    """Local chirality of the full-bandwidth map ``C`` (the finalists' round measure)."""
    sp1, sp2 = pr.sp1, pr.sp2
    Tf = pr.s2[fm_to_p2p(C, sp1.evecs, sp2.evecs[pr.s2], dtype=np.float32)]
    img = smooth_image(Tf, sp1.evecs, sp2.evecs, sp1.mass, sp2.mass, sp2.vertices, k=60)
    return float(local_chirality(Tf, sc.f1o, img, sc.n2, sc.fa1)[0])


def best_finalist(pr: FullProblem, sc: Screening, finalists: list[dict], progress=None) -> dict:
    """The winner among the refined finalists (each has ``C_final``); with several, each gets
    its ``final_chirality``, ``final_shot``, ``final_distortion`` and ``final_score``."""
    if len(finalists) == 1:
        return finalists[0]
    p = pr.params
    elastic = uses_elastic(pr)

    def score_finalist(f):  # fills f's final_* entries (each finalist in its own thread)
        f["final_chirality"] = final_chirality(pr, sc, f["C_final"])
        Ts = fm_to_p2p(f["C_final"], pr.sp1.evecs[sc.c1], pr.sp2.evecs[sc.c2], dtype=F32)
        f["final_shot"] = shot_agreement(Ts, sc.shot_screen) if sc.shot_screen else 0.0
        f["final_score"] = f["final_chirality"] + p.w_final_shot * f["final_shot"]
        if elastic and p.w_final_distortion:
            full_resolution_map(pr, f, progress)
            f["final_distortion"] = f["elastic"].distortion
            f["final_score"] -= p.w_final_distortion * f["final_distortion"]

    parallel_map(score_finalist, finalists)
    return max(finalists, key=lambda f: f["final_score"])


def choice_quality(pr: FullProblem, sc: Screening, best: dict, finalists: list[dict], cands: list[dict]) -> dict:
    """:func:`~nrp_core.fmaps.full.quality.map_quality` of the chosen candidate ``best``: its
    final chirality, its margin over the other finalists, or else over the best coarse
    candidate with a different map, and its elastic distortion."""
    chir = best["final_chirality"] if "final_chirality" in best else final_chirality(pr, sc, best["C_final"])
    others = [f for f in finalists if f is not best and "final_score" in f]
    if others:
        margin = best["final_score"] - max(f["final_score"] for f in others)
    else:
        rivals = [
            c["selection"]
            for c in cands
            if c is not best
            and c.get("selection") is not None
            and np.mean(c["T_screen"] == best["T_screen"]) < pr.params.finalist_overlap
        ]
        margin = best["selection"] - max(rivals) if rivals and best.get("selection") is not None else None
    distortion = best["elastic"].distortion if uses_elastic(pr) and "elastic" in best else None
    return map_quality(chir, margin, distortion)

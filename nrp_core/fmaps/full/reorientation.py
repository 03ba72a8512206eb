"""Stage 3 of full matching: re-orient the candidates that reverse orientation.

A candidate whose local chirality is below ``reorient_below`` is often a front/back
reflection that keeps the extremities right. Its first ``n_landmarks`` sample matches (one
re-solve per count) are re-solved under orientation preservation
(:func:`nrp_core.fmaps.reorient.reoriented_map`) and scored like any candidate; landmark
sets within ``landmark_tol`` of an earlier one are solved once.
"""

from __future__ import annotations

import numpy as np

from nrp_core.fmaps.full.problem import FullProblem
from nrp_core.fmaps.full.screening import Screening
from nrp_core.fmaps.reorient import base_equations, reoriented_map
from nrp_core.parallel import parallel_map


def reoriented_candidates(pr: FullProblem, sc: Screening, cands: list[dict]) -> list[dict]:
    """The scored re-solves (candidate dicts labelled ``'reoriented'``) of the reversing candidates."""
    p = pr.params
    landmark_counts = [n for n in np.atleast_1d(p.n_landmarks).astype(int) if n > 0]
    if p.reorient_below is None or not landmark_counts:
        return []
    seen: list[np.ndarray] = []
    jobs = []
    for c, n_lm in [(c, n) for c in cands if c["local_chirality"] < p.reorient_below for n in landmark_counts]:
        L1 = sc.c1[:n_lm]
        L2 = sc.c2[c["T_screen"][:n_lm]]
        P = pr.sp2.vertices[L2]  # unit-area units
        if any(len(Q) == len(P) and np.all(np.linalg.norm(P - Q, axis=1) < p.landmark_tol) for Q in seen):
            continue  # (nearly) the same landmark pairs as an earlier re-solve
        seen.append(P)
        jobs.append((c, L1, L2))
    base = base_equations(pr.A, pr.B, pr.sp1, pr.sp2, pr.orient) if jobs else None

    def reorient(job):
        c, L1, L2 = job
        C0 = reoriented_map(pr.A, pr.B, pr.sp1, pr.sp2, L1, L2, pr.orient, base=base)
        Cp = sc.zoomout_to(C0, sc.k_pre)
        return sc.evaluate("reoriented", (str(c["w_orient"]), str(c["sign"])), Cp, sc.descr_residual(Cp, sc.k_pre))

    return parallel_map(reorient, jobs)

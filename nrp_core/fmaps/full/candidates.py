"""Stage 1 of full matching: the initial functional maps (candidates).

Each candidate is ``(label, tag, C0)`` with ``C0`` a square functional map (at most
``ki x ki``; sign seeds are smaller, ZoomOut grows them):

- ``(w_orient, +-1.0, C)``: the exact quadratic solves
  (:func:`nrp_core.fmaps.energies.solve_fm`) with the orientation-preserving (+1) and, with
  ``try_flip``, the orientation-reversing (-1) term, for each ``w_orient`` weight: a map and
  its mirror;
- ``('rigid', 0.0, C)``: with ``use_rigid_candidate``, rigid ICP after alignment, pulled back;
- ``('signs', signs, diag(c00, *signs))``: ZoomOut seeds on the first ``n_sign_seeds``
  eigenfunctions, every sign pattern;
- ``('geodesic', i, C)``: with ``geodesic_candidate='always'``, the pose-independent seeds of
  :mod:`nrp_core.fmaps.geodesic_seed` (:func:`geodesic_seeds`);
- ``('shot', seed, C)``: SHOT nearest-neighbour maps on a few basis functions
  (:mod:`nrp_core.fmaps.shot_seeds`; extrinsic, not mirror-symmetric).
"""

from __future__ import annotations

import itertools

import numpy as np

from nrp_core.baselines import rigid_icp_map
from nrp_core.fmaps.conversions import p2p_to_fm
from nrp_core.fmaps.energies import solve_fm
from nrp_core.fmaps.full.problem import FullProblem
from nrp_core.fmaps.geodesic_seed import geodesic_seed_maps
from nrp_core.fmaps.shot_seeds import shot_seed_maps


def geodesic_seeds(pr: FullProblem) -> list[np.ndarray]:
    """The pose-independent seeds as ``(ki, ki)`` functional maps (a list, maybe empty)."""
    return [p2p_to_fm(T_g, pr.P1, pr.P2, pr.sp1.mass) for T_g in geodesic_seed_maps(pr.source, pr.target)]


def initial_maps(pr: FullProblem) -> list[tuple]:
    """Every candidate ``(label, tag, C0)`` of the pair, in a fixed order (module docstring)."""
    p, sp1, sp2, ki = pr.params, pr.sp1, pr.sp2, pr.ki
    signs = [1.0, -1.0] if p.try_flip else [1.0]
    worients = tuple(p.w_orient) if isinstance(p.w_orient, (tuple, list)) else (p.w_orient,)
    C0s = [
        (
            wo,
            sg,
            solve_fm(
                pr.A,
                pr.B,
                sp1.evals[:ki],
                sp2.evals[:ki],
                w_descr=p.w_descr,
                w_lap=p.w_lap,
                orient=pr.orient,
                w_orient=wo,
                orient_sign=sg,
                dcomm=pr.dcomm,
                w_dcomm=p.w_dcomm,
            ),
        )
        for wo in worients
        for sg in signs
    ]
    if p.use_rigid_candidate:  # an extrinsic candidate: rigid ICP after alignment, as a pull-back
        T_r = rigid_icp_map(pr.source, pr.target, n_iter=15, n_points=1500)
        C0s.append(("rigid", 0.0, p2p_to_fm(T_r, pr.P1, pr.P2, sp1.mass)))
    if p.n_sign_seeds:  # ZoomOut seeds diag(+-1) on the first eigenfunctions (ZoomOut README's recipe), all signs
        c00 = float(np.sign(sp1.evecs[:, 0].sum()) * np.sign(sp2.evecs[:, 0].sum()))
        for sg_ in itertools.product([1.0, -1.0], repeat=p.n_sign_seeds):
            C0s.append(("signs", sg_, np.diag([c00, *sg_])))
    if pr.geodesic_candidate == "always":
        C0s.extend(("geodesic", float(i), C_g) for i, C_g in enumerate(geodesic_seeds(pr)))
    if p.shot_seeds:  # extrinsic, chirality-aware seeds from SHOT matches on the samples
        for seed, C in shot_seed_maps(
            pr.source, pr.target, sp1.evecs, sp2.evecs, pr.s1, pr.s2, p.shot_seeds, descriptors=pr.shot_desc
        ):
            C0s.append(("shot", seed, C))
    return C0s

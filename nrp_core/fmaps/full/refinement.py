"""Stage 5 of full matching: refinement to ``k_final``, the full-resolution map, the elastic step.

- :func:`refine_to_final`: ZoomOut of a ``(k_mid, k_mid)`` map to ``(k_final, k_final)`` on
  the refinement samples, two-way (``refine='bijective'``: both directions, each the other's
  inverse, which avoids many-to-one patches) or one-way (``refine='zoomout'``);
- :func:`full_resolution_map`: every source vertex's nearest target vertex in the spectral
  embedding (single precision on meshes above ``n_coverage`` vertices) and, with the elastic
  step (:mod:`nrp_core.fmaps.elastic`), the source bent as rigidly as possible onto the
  target, anchored at its images: each source vertex takes the target vertex nearest its
  deformed position;
- :func:`surface_points`: each deformed source vertex as a point on a target triangle.
"""

from __future__ import annotations

import numpy as np

from nrp_core.errors import NRPInputError
from nrp_core.fmaps.conversions import fm_to_p2p
from nrp_core.fmaps.elastic import elastic_refine, surface_points_near
from nrp_core.fmaps.full.problem import FullProblem
from nrp_core.fmaps.zoomout import zoomout, zoomout_bijective
from nrp_core.geodesics.fps import farthest_point_samples
from nrp_core.progress import stage


def use_final_samples(pr: FullProblem) -> None:
    """With ``n_final_samples > n_samples``, replace the problem's samples by that many (FPS:
    the old samples are their prefix) for the final refinement and the stages after it."""
    p = pr.params
    if p.n_final_samples and p.n_final_samples > p.n_samples:
        pr.s1 = farthest_point_samples(pr.sp1.vertices, p.n_final_samples)
        pr.s2 = farthest_point_samples(pr.sp2.vertices, p.n_final_samples)


def refine_to_final(pr: FullProblem, C_mid: np.ndarray) -> np.ndarray:
    """``(k_final, k_final)`` refinement of ``C_mid`` on the problem's samples (module docstring)."""
    p, sp1, sp2 = pr.params, pr.sp1, pr.sp2
    if p.refine == "bijective":  # both directions, each the other's inverse (two-way ZoomOut)
        C12, C21 = zoomout_bijective(
            C_mid,
            C_mid.T.copy(),
            sp1.evecs,
            sp2.evecs,
            k_final=p.k_final,
            step=p.final_step,
            samples1=pr.s1,
            samples2=pr.s2,
        )
        return 0.5 * (C12 + C21.T)
    if p.refine == "zoomout":
        return zoomout(
            C_mid,
            sp1.evecs,
            sp2.evecs,
            sp1.mass,
            k_final=p.k_final,
            step=p.final_step,
            samples1=pr.s1,
            samples2=pr.s2,
            return_p2p=False,
        )
    raise NRPInputError(f"unknown refine '{p.refine}'. Fix: use 'zoomout' or 'bijective'.")


def uses_elastic(pr: FullProblem) -> bool:
    """Whether the elastic step runs: asked for, and both shapes are surfaces."""
    return pr.params.elastic and not (pr.source.is_point_cloud or pr.target.is_point_cloud)


def full_resolution_map(pr: FullProblem, f: dict, progress=None) -> tuple[np.ndarray, np.ndarray]:
    """The finalist ``f``'s full-resolution map ``(T (n1,) int64, dist (n1,))`` from its
    ``C_final``, kept in ``f['T_full']``; with the elastic step also ``f['elastic']``
    (:class:`nrp_core.fmaps.elastic` fit). Computed once per finalist."""
    if "T_full" not in f:
        stage(progress, 0.7, 0.74, "full-resolution map")
        f["T_full"] = fm_to_p2p(
            f["C_final"], pr.sp1.evecs, pr.sp2.evecs, return_dist=True, dtype=np.float32 if pr.large else np.float64
        )
        if uses_elastic(pr):
            stage(progress, 0.74, 0.97, "elastic refinement")
            f["elastic"] = elastic_refine(
                pr.source, pr.target, f["T_full"][0], weight_vertices=pr.params.elastic_weight_vertices
            )
    return f["T_full"]


def surface_points(pr: FullProblem, f: dict, progress=None) -> tuple[np.ndarray, np.ndarray]:
    """``(face (n1,) int64, bary (n1, 3))``: the elastic fit of ``f`` as points on target triangles."""
    stage(progress, 0.97, 1.0, "surface points")
    return surface_points_near(f["elastic"].deformed, pr.target)

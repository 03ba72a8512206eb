"""A second opinion for doubtful full maps: match the other way round and compare.

When the chosen map's quality (:mod:`nrp_core.fmaps.full.quality`) is below
:data:`RECHECK_BELOW`, the target is matched onto the source as well. The two maps should
be each other's inverse: the cycle source -> target -> source should come back near where it
started. When it does not (mean cycle distance above :data:`MAX_CYCLE` sqrt(source area)),
one of the two maps is wrong; the one with the higher quality is kept. A kept reverse map is
turned around (each source vertex takes the target vertex whose reverse image lies nearest
to it) and bent onto the target by the elastic step like any full map.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from scipy.spatial import cKDTree

from nrp_core.fmaps.elastic import elastic_refine, surface_points_near
from nrp_core.fmaps.full.quality import quality_of
from nrp_core.fmaps.full.result import FullResult
from nrp_core.fmaps.params import FullParams
from nrp_core.mesh.shape import Shape

#: maps of a lower quality get the reverse match
RECHECK_BELOW = 0.5
#: share of the progress bar the forward match moves (the reverse match, when it runs, the rest)
FORWARD_SHARE = 0.6
#: a mean cycle distance above this (x the source's sqrt area) means the two directions disagree
MAX_CYCLE = 0.1


def cycle_distance(source: Shape, T_forward: np.ndarray, T_reverse: np.ndarray) -> float:
    """Mean distance ``|x[T_reverse[T_forward[i]]] - x[i]|`` over the source vertices, per sqrt(source area)."""
    X = source.vertices
    return float(np.mean(np.linalg.norm(X[T_reverse[T_forward]] - X, axis=1)) / source.sqrt_area)


def agreed_both_ways(meta: dict) -> bool:
    """Whether a map's ``meta`` records a second opinion (``meta['two_way']``) whose reverse
    match came back within :data:`MAX_CYCLE`: two independent solves found the same map."""
    info = meta.get("two_way")
    return bool(info) and float(info.get("cycle", np.inf)) <= MAX_CYCLE


def turned_around(source: Shape, T_reverse: np.ndarray) -> np.ndarray:
    """``(n_source,) int64``: for each source vertex the target vertex whose image under
    ``T_reverse (n_target,)`` (target -> source, internal ids) lies nearest to it."""
    _, j = cKDTree(source.vertices[T_reverse]).query(source.vertices)
    return np.asarray(j, dtype=np.int64)


def with_second_opinion(
    solver: Callable[..., FullResult], source: Shape, target: Shape, params: FullParams, *, progress=None, cache=None
) -> FullResult:
    """``solver(source, target, params)``, checked against ``solver(target, source, params)`` when doubtful.

    ``progress`` and ``cache`` go to both solves; the forward one reports over the first
    :data:`FORWARD_SHARE` of the bar, the reverse one over the rest. ``meta['two_way']`` records the check (both
    qualities, the cycle distance, which map was kept) whenever it ran.
    """
    forward_progress = reverse_progress = None
    if progress is not None:  # each match moves its own share of the bar (a skipped reverse: a jump to the end)

        def forward_progress(f, m):
            progress(FORWARD_SHARE * f, m)

        def reverse_progress(f, m):
            progress(FORWARD_SHARE + (1.0 - FORWARD_SHARE) * f, f"second opinion, target onto source: {m}")

    res = solver(source, target, params, progress=forward_progress, cache=cache)
    q = quality_of(res.meta)
    if q is None or q >= RECHECK_BELOW:
        return res

    rev = solver(target, source, params, progress=reverse_progress, cache=cache)
    q_rev = quality_of(rev.meta)
    cycle = cycle_distance(source, res.T, rev.T)
    info = {"quality_forward": q, "quality_reverse": q_rev, "cycle": cycle, "kept": "forward"}
    meta = dict(res.meta)
    meta["two_way"] = info
    if cycle <= MAX_CYCLE or q_rev is None or q_rev <= q:
        res.meta = meta
        return res
    info["kept"] = "reverse"
    meta["quality"] = dict(rev.meta["quality"])
    T0 = turned_around(source, rev.T)
    if params.elastic and not (source.is_point_cloud or target.is_point_cloud):
        fit = elastic_refine(source, target, T0, weight_vertices=params.elastic_weight_vertices)
        face, bary = surface_points_near(fit.deformed, target)
        residual = np.linalg.norm(fit.deformed - target.vertices[fit.T], axis=1) / target.sqrt_area
        return FullResult(fit.T, rev.C.T.copy(), residual, meta, [], face, bary)
    residual = np.linalg.norm(source.vertices[rev.T[T0]] - source.vertices, axis=1) / source.sqrt_area
    return FullResult(T0, rev.C.T.copy(), residual, meta, [], None, None)

"""Partial to partial: both shapes partial, overlap unknown.

Runs the part-to-whole solver (:func:`nrp_core.fmaps.partial.match_partial`) in both
directions, each time treating the other shape as the "whole", and keeps the source
vertices whose round trip ``T_ba(T_ab(x))`` comes back near ``x`` (within ``cycle_tol``
times sqrt(source area), Euclidean on the source): that set is the estimated overlap on
the source; its image is the overlap on the target. Everything else gets -1.
"""

from __future__ import annotations

import time

import numpy as np

from nrp_core.fmaps.partial import PartialResult, match_partial
from nrp_core.mesh.shape import Shape


def match_partial2partial(source: Shape, target: Shape, *, cycle_tol: float = 0.08, progress=None, **options) -> PartialResult:
    """Map ``source`` -> ``target`` on their estimated overlap; -1 elsewhere."""
    t0 = time.perf_counter()

    def sub(lo, hi):
        return (lambda f, m: progress(lo + (hi - lo) * f, m)) if progress else None

    ab = match_partial(source, target, progress=sub(0.0, 0.5), check_area=False, **options)
    ba = match_partial(target, source, progress=sub(0.5, 1.0), check_area=False, **options)
    T = ab.T.copy()
    ok = T >= 0
    back = np.full_like(T, -1)
    back[ok] = ba.T[T[ok]]
    good = ok & (back >= 0)
    d = np.full(T.shape, np.inf)
    d[good] = np.linalg.norm(source.vertices[good] - source.vertices[back[good]], axis=1) / max(source.sqrt_area, 1e-300)
    keep = d < cycle_tol
    T[~keep] = -1
    region = np.zeros(target.n_vertices, dtype=bool)
    region[T[keep]] = True
    # close the image by one ring so the region is a surface patch, not scattered hits
    e = target.edges
    grown = region.copy()
    grown[e[region[e[:, 0]], 1]] = True
    grown[e[region[e[:, 1]], 0]] = True
    conf = np.where(keep, ab.confidence * np.exp(-0.5 * (np.where(np.isfinite(d), d, 1.0) / cycle_tol) ** 2), 0.0)
    meta = {"method": "partial-to-partial (two partial fmaps + cycle consistency)", "cycle_tol": cycle_tol,
            "forward": ab.meta, "backward": ba.meta, "overlap_fraction": float(keep.mean()),
            "timings": {"total": time.perf_counter() - t0}}
    return PartialResult(T, conf, grown, ab.C, meta)

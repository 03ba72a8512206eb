"""Partial to partial: both shapes partial, overlap unknown.

Overlap first, then the map:

1. sparse consistent matches (:func:`nrp_core.fmaps.p2p_sparse.consistent_matches`):
   multi-scale SHOT candidates (one absolute radius set on both shapes) filtered by
   preservation of geodesic distances; they lie in the overlap by construction;
2. dense map and both overlaps from those landmarks
   (:func:`nrp_core.fmaps.p2p_dense.dense_from_landmarks`): geodesic distances to the
   landmarks as the per-vertex embedding, nearest neighbours both ways, the overlap on each
   side = the vertices whose round trip comes back;
3. refinement: ``n_refine`` times, new landmarks = farthest-point samples of the source
   overlap and their current images, then step 2 again (denser, better spread landmarks).

Source vertices off the estimated overlap get -1; ``target_region`` is the overlap on the
target. All tolerances are fractions of ``sqrt(max(area_source, area_target))``.
"""

from __future__ import annotations

import time

import numpy as np

from nrp_core.errors import NRPInputError
from nrp_core.fmaps.p2p_dense import dense_from_landmarks
from nrp_core.fmaps.p2p_sparse import consistent_matches
from nrp_core.fmaps.partial_result import PartialResult
from nrp_core.fmaps.shot_pairs import shot_pair
from nrp_core.geodesics.fps import farthest_point_samples
from nrp_core.mesh.shape import Shape
from nrp_core.progress import reports_progress

#: SHOT support radii, fractions of sqrt(max area); their descriptors are concatenated
SHOT_RADII = (0.08, 0.12, 0.2)


@reports_progress
def match_partial2partial(
    source: Shape,
    target: Shape,
    *,
    shot_radii: tuple[float, ...] = SHOT_RADII,
    n_source: int = 300,
    n_target: int = 600,
    k_candidates: int = 6,
    rho: float = 0.35,
    cycle_tol: float = 0.06,
    cost_tol: float | None = 0.045,
    n_refine: int = 3,
    reach: float | None = 0.15,
    n_landmarks: int = 60,
    min_matches: int = 4,
    ratios: tuple[float, ...] = (1.0,),
    progress=None,
) -> PartialResult:
    """Map ``source`` -> ``target`` on their estimated overlap; -1 elsewhere.

    Returns a :class:`~nrp_core.fmaps.partial_result.PartialResult`: ``T (n_s,) int64`` internal target
    ids or -1, ``confidence (n_s,)`` in [0, 1], ``target_region (n_t,) bool``; ``C`` is an empty
    ``(0, 0)`` array (no functional map is solved); the source overlap is ``T >= 0``. The
    parameters are those of :class:`nrp_core.fmaps.params.PartialToPartialParams`.
    """
    t0 = time.perf_counter()
    report = progress or (lambda f, m: None)
    if not shot_radii or min(shot_radii) <= 0:
        raise NRPInputError(
            f"shot_radii={shot_radii!r}: need positive radii. Fix: pass e.g. shot_radii=(0.08, 0.12, 0.2)."
        )
    scale = float(np.sqrt(max(source.area, target.area)))
    timings = {}
    report(0.0, "SHOT descriptors")
    pairs = [shot_pair(source, target, r * scale) for r in shot_radii]
    ds = np.hstack([a for a, _ in pairs])
    dt = np.hstack([b for _, b in pairs])
    timings["shot"] = time.perf_counter() - t0
    report(0.3, "consistent sparse matches")
    sm = consistent_matches(
        source, target, ds, dt, n_source=n_source, n_target=n_target, k_candidates=k_candidates, ratios=ratios
    )
    timings["sparse"] = time.perf_counter() - t0 - timings["shot"]
    meta = {
        "method": "partial-to-partial (SHOT + geodesic consistency, landmark-geodesic dense map, cycle overlap)",
        "n_sparse": int(sm.src.size),
        "scale": scale,
        "size_ratio": sm.ratio,
        "cycle_tol": cycle_tol,
        "rho": rho,
    }
    if sm.src.size < min_matches:
        meta["overlap_fraction"] = 0.0
        meta["timings"] = timings
        meta["warning"] = f"only {sm.src.size} consistent matches: no overlap found"
        return PartialResult(
            np.full(source.n_vertices, -1, np.int64),
            np.zeros(source.n_vertices),
            np.zeros(target.n_vertices, bool),
            np.zeros((0, 0)),
            meta,
        )
    report(0.5, "dense map")
    d = dense_from_landmarks(
        source,
        target,
        sm.src,
        sm.tgt,
        scale,
        rho=rho,
        cycle_tol=cycle_tol,
        cost_tol=cost_tol,
        reach=reach,
        ratio=sm.ratio,
    )
    for it in range(n_refine):
        report(0.6 + 0.3 * it / max(n_refine, 1), "refining")
        idx = np.flatnonzero(d.source_region)
        if idx.size < min_matches:
            break
        pick = idx[farthest_point_samples(source.vertices[idx], n_landmarks)]
        d = dense_from_landmarks(
            source,
            target,
            pick,
            d.T_full[pick],
            scale,
            rho=rho,
            cycle_tol=cycle_tol,
            cost_tol=cost_tol,
            anchors=(sm.src, sm.tgt),
            reach=reach,
            ratio=sm.ratio,
        )
    timings["dense"] = time.perf_counter() - t0 - timings["shot"] - timings["sparse"]
    conf = np.where(d.source_region, np.exp(-0.5 * (d.cycle / cycle_tol) ** 2), 0.0)
    timings["total"] = time.perf_counter() - t0
    meta.update(
        {
            "overlap_fraction": float(d.source_region.mean()),
            "target_overlap_fraction": float(d.target_region.mean()),
            "timings": timings,
        }
    )
    report(1.0, "done")
    return PartialResult(d.T, conf, d.target_region, np.zeros((0, 0)), meta)

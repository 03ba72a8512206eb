"""Choosing a part -> whole map among rigid placements, a partial-to-partial map and the spectral map.

The rigid placements of :mod:`nrp_core.fmaps.partial_rigid` are ranked by their trimmed
residual, which cannot tell a lower leg on the template's leg from the same cylinder on an
arm, nor a torso in a different pose from a good fit. Here every candidate is scored by how
well it preserves SHOT descriptors on the part's interior
(:func:`~nrp_core.fmaps.shot_pairs.shot_agreement`, median descriptor distance, lower is
better), and the partial-to-partial map of :mod:`nrp_core.fmaps.partial2partial` (SHOT
matches kept by geodesic consistency: pose-independent) joins the pool. The best few are
each re-mapped by geodesic distances to their trusted landmarks
(:func:`~nrp_core.fmaps.part_remap.geodesic_remap`) and bent onto the whole
(:func:`~nrp_core.fmaps.elastic.elastic_refine`); the final score is the SHOT agreement of
the refined map plus 3 x its elastic distortion (a wrong placement must stretch the part).
The raw SHOT agreement alone can prefer a wrong placement that the residual ranked right;
the refined score needs many placements, since the one right placement of a limb can be far
down the residual order.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from nrp_core.fmaps.elastic import elastic_refine
from nrp_core.fmaps.map_orientation import orientation_score
from nrp_core.fmaps.part_remap import fill_unmatched, geodesic_remap, map_scale
from nrp_core.fmaps.partial2partial import match_partial2partial
from nrp_core.fmaps.shot_pairs import interior_mask, shot_agreement, shot_pair
from nrp_core.geodesics.fps import farthest_point_samples
from nrp_core.mesh.shape import Shape
from nrp_core.parallel import parallel_map


@dataclass
class PartCandidate:
    """A complete part -> whole map ``T (n_part,) int64`` (internal ids), the part vertices where
    it is trusted ``trusted (n_part,) bool``, its size ratio ``scale`` (whole units per part
    unit) and whether a geodesic re-mapping can help it (``remap``)."""

    name: str
    T: np.ndarray
    trusted: np.ndarray
    scale: float
    remap: bool = True


@dataclass
class PartChoice:
    """The refined map ``T (n_part,) int64``; ``dist (n_part,) float64``: distance of each deformed
    part vertex to its image, per sqrt(whole area); ``chosen``: the winning candidate's name;
    ``scores``: SHOT agreement per candidate name; ``distortion``: the elastic fit's ARAP energy."""

    T: np.ndarray
    dist: np.ndarray
    chosen: str
    scores: dict = field(default_factory=dict)
    distortion: float = 0.0


def rigid_pool(rigid_maps: list[dict], tight: float = 0.01, fits_everywhere: float = 0.95) -> list[PartCandidate]:
    """Candidates from :func:`~nrp_core.fmaps.partial_rigid.rigid_candidate_maps` output: trusted where
    the placed part lies within ``tight`` x sqrt(whole area) of the whole. A placement trusted
    on at least ``fits_everywhere`` of the part is not re-mapped (nothing is in another pose;
    the nearest points are already exact where the part is a rigid copy of its region)."""
    out = []
    for k, c in enumerate(rigid_maps):
        trusted = c["dist"] < tight
        out.append(
            PartCandidate(f"rigid{k}", c["T"], trusted, float(c["scale"]), bool(trusted.mean() < fits_everywhere))
        )
    return out


def p2p_candidate(part: Shape, whole: Shape, min_matched: int = 20) -> PartCandidate | None:
    """The partial-to-partial map as a candidate (trusted on its overlap, completed elsewhere);
    ``None`` when it matches fewer than ``min_matched`` vertices."""
    res = match_partial2partial(part, whole)
    matched = res.T >= 0
    if matched.sum() < min_matched:
        return None
    return PartCandidate("p2p", fill_unmatched(part, res.T), matched, map_scale(part, whole, res.T))


def choose_part_map(
    part: Shape,
    whole: Shape,
    pool: list[PartCandidate],
    *,
    shot_radius: float = 0.0675,
    n_rows: int = 1500,
    remap: bool = True,
    n_landmarks: int = 60,
    n_finalists: int = 4,
    w_distortion: float = 3.0,
    min_orientation: float = 0.5,
) -> PartChoice:
    """Shortlist ``pool`` by SHOT agreement, refine the finalists, keep the best refined map.

    The ``n_finalists`` candidates of lowest SHOT agreement (plus ``p2p``, always) are each
    re-mapped geodesically (``remap``; not a candidate whose own ``remap`` is False) and bent
    onto the whole; a finalist's final score is the SHOT agreement of its refined map plus
    ``w_distortion`` x its elastic distortion (a wrong placement must stretch the part to lie
    on the whole). Finalists whose refined map reverses the orientation on more than
    ``1 - min_orientation`` of the part's area (a mirrored limb) are dropped unless all do.
    ``shot_radius``: SHOT support, fraction of the whole's sqrt(area) (the rule's weights suit
    0.0675); agreements are taken on ``n_rows`` farthest-point
    samples of the part's interior (farther than one support radius from its boundary; all
    samples when fewer than 20 are interior)."""
    radius = shot_radius * whole.sqrt_area
    Sp, Sw = shot_pair(part, whole, radius)
    rows = farthest_point_samples(part.vertices, min(n_rows, part.n_vertices))
    inner = rows[interior_mask(part, radius)[rows]]
    rows = inner if inner.size >= 20 else rows
    scores = {c.name: shot_agreement(c.T, Sp, Sw, rows) for c in pool}
    ranked = sorted(pool, key=lambda c: scores[c.name])
    finalists = ranked[:n_finalists] + [c for c in ranked[n_finalists:] if c.name == "p2p"]

    def fit_finalist(c):  # one thread per finalist (nrp_core.parallel)
        redo = remap and c.remap
        T = geodesic_remap(part, whole, c.T, c.trusted, scale=c.scale, n_landmarks=n_landmarks) if redo else c.T
        fit = elastic_refine(part, whole, T, scale=c.scale)
        final = shot_agreement(fit.T, Sp, Sw, rows) + w_distortion * fit.distortion
        return c.name, fit, final, orientation_score(part, whole, fit.T)[0]

    results = parallel_map(fit_finalist, finalists)
    kept = [r for r in results if r[3] >= min_orientation] or results
    name, fit, _, _ = min(kept, key=lambda r: r[2])
    dist = np.linalg.norm(fit.deformed - whole.vertices[fit.T], axis=1) / whole.sqrt_area
    scores.update({f"{n}:final": f for n, _, f, _ in results})
    scores.update({f"{n}:orientation": o for n, _, _, o in results})
    return PartChoice(fit.T, dist, name, scores, fit.distortion)

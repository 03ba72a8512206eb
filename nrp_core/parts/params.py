"""Parameters of :func:`nrp_core.parts.find_parts` (:class:`PartsParams`, on :mod:`nrp_core.params`).

Lengths given as fractions are relative to ``D``, the Euclidean bounding-box diagonal of
the query part (a cheap, deterministic stand-in for its diameter). The number of parts
``k`` is an argument of :func:`~nrp_core.parts.find_parts`, not a parameter.
"""

from __future__ import annotations

from dataclasses import dataclass

from nrp_core.params import Params, documented, param

DESCRIPTORS = ("shot",)
RESOLUTION_MODES = ("auto", "proxy", "full")
_FLAG = (True, False)


@documented
@dataclass(frozen=True)
class PartsParams(Params):
    """Parameters of finding the parts of a target like a query part (:mod:`nrp_core.parts`)."""

    MODE = "parts"
    FOR = "find_parts"

    c0: float = param(
        0.7,
        "threshold of the pairwise consistency of two correspondences (nrp_core.parts.consistency)",
        lo=0,
        hi=1,
        hi_open=True,
    )
    delta: float = param(0.25, "geodesic disc radius, fraction of the query diameter D", lo=0, hi=1, lo_open=True)
    r: float = param(
        2.0, "percent of |Q| taken as raw candidates per query vertex (|C| = r% |Q| x |Q_s|)", lo=0, hi=10, lo_open=True
    )
    min_candidates: int = param(
        12,
        "raw candidates per query vertex at least (per mesh of a scene with per_mesh_candidates)",
        lo=1,
        integer=True,
    )
    h: int = param(10, "proposals per query vertex and propagation round", lo=1, integer=True)
    query_samples: int = param(
        250, "query vertices (farthest-point samples) of the sparse stage; the dense stage uses all", lo=1, integer=True
    )
    shot_radius: float = param(
        0.12,
        "SHOT support radius, fraction of D (absolute on both shapes, so a part and a scene use one scale)",
        lo=0,
        lo_open=True,
    )
    shot_min_edges: float = param(
        2.0,
        "lower bound on the SHOT radius in mean query edge lengths (radius used: max(shot_radius D, shot_min_edges e))",
        lo=0,
        lo_open=True,
    )
    descriptor: str = param("shot", "raw-correspondence descriptor", choices=DESCRIPTORS)
    tau_factor: float = param(
        1.5, "conflict-region rule tau = tau_factor sqrt(Area(Q)/Area(S)), in rings", lo=0, lo_open=True
    )
    min_cluster: int = param(4, "clusters with fewer sparse correspondences are ignored", lo=1, integer=True)
    max_rounds: int = param(15, "cap on propagation rounds (propagation stops earlier when stable)", lo=1, integer=True)
    n_anchors: int = param(16, "nearest matched anchors used per proposal", lo=1, integer=True)
    link_samples: int = param(
        64,
        "during propagation, a query pair is linked only when one end is among this many "
        "farthest-point samples of the query",
        lo=1,
        integer=True,
    )
    dp_tolerance: float = param(
        0.1,
        "fraction of inconsistent matched neighbours a correspondence may have and "
        "still pass diffusion pruning (0: strict)",
        lo=0,
        hi=1,
        hi_open=True,
    )
    overlap: float = param(
        0.3,
        "parts whose target vertex sets overlap more than this fraction of the smaller one "
        "are reported once (the better-scored one)",
        lo=0,
        hi=1,
        lo_open=True,
    )
    merge_sources: bool = param(
        False,
        "in the sparse stage, a correspondence consistent with several sources merges "
        "them (union-find) instead of being discarded",
        choices=_FLAG,
    )
    interior_samples: bool = param(
        True,
        "raw candidates only from query vertices farther than the SHOT radius from the query's border",
        choices=_FLAG,
    )
    extra_clusters: int = param(
        12,
        "clusters propagated beyond the number of parts (at least half of it), to "
        "replace parts dropped as duplicates or re-ranked",
        lo=1,
        integer=True,
    )
    allow_mirrored: bool = param(
        True,
        "report parts whose map reverses orientation (mirror images); they rank after "
        "every orientation-preserving part",
        choices=_FLAG,
    )
    mirror_weight: float = param(1e-3, "factor on a mirrored part's score (keeps the scores descending)", lo=0)
    max_parts_auto: int = param(
        30, "upper bound on the number of parts when it is chosen automatically", lo=1, integer=True
    )
    per_mesh_candidates: bool = param(
        True,
        "in a scene, take the raw candidates per query vertex in each mesh instead of over the whole scene",
        choices=_FLAG,
    )
    scene_interleave: bool = param(
        True,
        "in a scene, rank each mesh's best part before any mesh's second best (nrp_core.parts.rank)",
        choices=_FLAG,
    )
    trim: float = param(
        0.9,
        "drop dense correspondences whose squared SHOT distance exceeds this times the median "
        "over random query vertex pairs (chance level); 0 keeps all",
        lo=0,
    )
    gate_proposals: bool = param(
        True, "apply the anchor-distance bound of verify_anchors to propagation proposals too", choices=_FLAG
    )
    verify_anchors: bool = param(
        True,
        "drop dense correspondences whose geodesic distances to the cluster's anchors "
        "disagree by more than 1 - c0 (nrp_core.parts.verify)",
        choices=_FLAG,
    )
    side_margin: float = param(
        1.25,
        "a part is a mirror image when the mirrored query's clusters support its region "
        "more than the query's; within this factor both grow a dense map and the better "
        "descriptor fit decides (nrp_core.parts.chirality)",
        lo=1,
    )
    context_scale: float = param(
        0.05,
        "in a scene, a deviation of this (x sqrt(area)) of a part's place on its mesh "
        "from the other meshes' best parts costs as much as chance-level SHOT agreement "
        "(nrp_core.parts.context; 0 disables)",
        lo=0,
    )
    mirror_maps: bool = param(
        True,
        "a reported mirror-image part carries the dense map grown with the mirrored "
        "query's SHOT when that map fits its descriptors better",
        choices=_FLAG,
    )
    pair_check: bool = param(
        True,
        "in a scene, a mirror-image part is also judged by the geodesic distance from its "
        "anchor to its mesh's best same-side part, against the other meshes'",
        choices=_FLAG,
    )
    refill_clusters: int = param(
        0,
        "in a scene, a mesh left without a same-side part after the first pass grows up "
        "to this many of its next sparse clusters (0: off)",
        lo=0,
        integer=True,
    )
    whole_parts: bool = param(
        True,
        "make every found part whole: map every query vertex and label every target vertex of the "
        "part's region, from geodesic coordinates to anchors of its grown map (nrp_core.parts.completion)",
        choices=_FLAG,
    )
    whole_anchors: int = param(32, "anchors (geodesic coordinates per vertex) of a whole part", lo=3, integer=True)
    resolution: str = param(
        "auto",
        "auto: meshes finer than the common sample spacing are searched as decimated proxies and the "
        "result lifted to every vertex (nrp_core.parts.resolution); proxy: the same, named; full: "
        "search the meshes as they are",
        choices=RESOLUTION_MODES,
    )
    proxy_query_vertices: int = param(
        500, "the common spacing makes the query at most about this many vertices", lo=20, integer=True
    )
    proxy_scene_vertices: int = param(
        64000, "the common spacing makes the scene at most about this many vertices", lo=100, integer=True
    )

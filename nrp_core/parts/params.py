"""Parameters of :func:`nrp_core.parts.find_parts` (defaults from Tam et al. 2014).

Lengths given as fractions are relative to ``D``, the Euclidean bounding-box diagonal
of the query part (a cheap, deterministic stand-in for its diameter).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

from nrp_core.errors import NRPInputError

DESCRIPTORS = ("shot",)


@dataclass
class PartsParams:
    """All tunables; every field can be passed to ``find_parts(**params)``.

    c0: consistency threshold of Eqn 1-3 in [0, 1) (seed: 0.7).
    delta: geodesic disc radius as a fraction of the query diameter D (seed: 0.25).
    r: percent of |Q| taken as raw candidates per query vertex, |C| = r% |Q| x |Q_s|
       (seed: r in [1, 10]; its Figure 8 used r = 2, |C| = 11,880 for 594 vertices); at least
       ``min_candidates`` per vertex (per mesh of a scene with per_mesh_candidates).
    h: proposals per query vertex and propagation round (seed: 10).
    query_samples: query vertices used for the sparse stage (FPS); the seed uses all,
       we sample because |K| grows with |Q_s|^2 (dense stage always uses all).
    shot_radius: SHOT support radius as a fraction of D (absolute on both shapes so a
       part and a scene use the same scale).
    shot_min_edges: lower bound on the SHOT radius in mean query edge lengths (a small
       part, e.g. a 150-vertex hand, would otherwise get a support of ~2 edges: too few
       points per histogram); the radius used is max(shot_radius D, shot_min_edges e).
    descriptor: raw-correspondence descriptor; only 'shot' today.
    tau_factor: the conflict-region rule tau = tau_factor sqrt(Area(Q)/Area(S)) rings.
    min_cluster: clusters with fewer sparse correspondences are ignored.
    max_rounds: cap on propagation rounds (Algorithm 2 stops earlier when stable).
    n_anchors: nearest matched anchors used per proposal (the seed uses all in the disc).
    link_samples: during propagation, K links a query pair only when one end is among
       this many FPS samples of the query (cost control; the seed links whole discs).
    dp_tolerance: fraction of inconsistent matched neighbours a correspondence may have
       and still be accepted by diffusion pruning (0 = strict).
    overlap: parts whose target vertex sets overlap more than this fraction of the
       smaller one are reported once (the better-scored one).
    interior_samples: raw candidates only from query vertices farther than the SHOT
       radius from the query's border (their SHOT support is complete).
    merge_sources: in the sparse stage, let a correspondence consistent with several
       sources merge them (union-find) instead of discarding it (the seed discards).
    extra_clusters: clusters propagated beyond psi (at least psi/2), so parts dropped as
       duplicates or re-ranked by orientation can be replaced.
    allow_mirrored: report parts whose map reverses orientation (mirror images, e.g. the
       left leg for a right-leg query); they rank after all orientation-preserving parts.
    mirror_weight: factor on a mirrored part's score (keeps ``scores`` descending).
    max_parts_auto: upper bound on psi when it is chosen automatically.
    per_mesh_candidates: for a scene (several target meshes), take the raw candidates per
       query vertex in each mesh (the top m of every mesh) instead of over the whole scene.
    trim: drop dense correspondences whose squared SHOT distance exceeds ``trim`` times
       the median over random pairs of query vertices (chance level); 0 keeps all.
    context_scale: in a scene, a part's place on its mesh (nrp_core.parts.context) is
       compared with the other meshes' best parts; a deviation of ``context_scale``
       sqrt(area) costs as much as chance-level SHOT agreement when choosing each mesh's
       best part per side (0 disables; default 0.05, the usual true-positive radius).
    mirror_maps: a reported mirror-image part carries the dense map grown from the
       mirrored query's sparse cluster with the mirrored query's SHOT (query vertex i ->
       the counterpart of i on the other side) when that map fits its descriptors better
       than the map grown from the query's own cluster.
    pair_check: in a scene, a mirror-image part is also judged by the geodesic distance
       from its anchor to its mesh's best same-side part, against the other meshes' (a
       left-right limb distance is the same on every instance; nrp_core.parts.rank).
    refill_clusters: in a scene, a mesh left without a same-side part (or, when mirror
       images are wanted, without one) after the first pass grows up to this many of its
       next sparse clusters (default 0, off: on the 594-vertex centaur crop, 3 gave
       centaur1 a same-side part, but a wrong one; 5/6 either way).
    side_margin: a part is a mirror image when the mirrored query's sparse clusters support
       its region more than the query's; when the two are within this factor, both grow a
       dense map there and the better descriptor fit decides (nrp_core.parts.chirality).
    verify_anchors: drop dense correspondences whose geodesic distances to anchors of the
       seed cluster disagree by more than 1 - c0 (nrp_core.parts.verify).
    gate_proposals: apply the same bound to propagation proposals (Propose, seed 6.1).
    scene_interleave: for a scene, rank each mesh's best part before any mesh's second
       best (same-side parts first, then mirror images; see nrp_core.parts.rank).
    """

    c0: float = 0.7
    delta: float = 0.25
    r: float = 2.0
    min_candidates: int = 12
    h: int = 10
    query_samples: int = 250
    shot_radius: float = 0.12
    shot_min_edges: float = 2.0
    descriptor: str = "shot"
    tau_factor: float = 1.5
    min_cluster: int = 4
    max_rounds: int = 15
    n_anchors: int = 16
    link_samples: int = 64
    dp_tolerance: float = 0.1
    overlap: float = 0.3
    merge_sources: bool = False
    interior_samples: bool = True
    extra_clusters: int = 12
    allow_mirrored: bool = True
    mirror_weight: float = 1e-3
    max_parts_auto: int = 30
    per_mesh_candidates: bool = True
    scene_interleave: bool = True
    trim: float = 0.9
    gate_proposals: bool = True
    verify_anchors: bool = True
    side_margin: float = 1.25
    context_scale: float = 0.05
    mirror_maps: bool = True
    pair_check: bool = True
    refill_clusters: int = 0

    def validate(self) -> "PartsParams":
        if not (0.0 <= self.c0 < 1.0):
            raise NRPInputError(f"c0 must lie in [0, 1), got {self.c0}. Fix: use e.g. c0=0.7.")
        for name in ("delta", "r", "shot_radius", "tau_factor", "shot_min_edges"):
            if not (float(getattr(self, name)) > 0):
                raise NRPInputError(f"{name} must be positive, got {getattr(self, name)}. Fix: see PartsParams for defaults.")
        if not (self.delta <= 1.0):
            raise NRPInputError(f"delta must be at most 1 (a disc as wide as the query), got {self.delta}. Fix: use e.g. delta=0.25.")
        if not (self.r <= 10.0):
            raise NRPInputError(f"r must be at most 10 (percent of the query's vertices; the seed's range is 1-10), got {self.r}. "
                                "Fix: use e.g. r=2.")
        if int(self.refill_clusters) < 0:
            raise NRPInputError(f"refill_clusters must be >= 0, got {self.refill_clusters}. Fix: use 0 (off) or a small count such as 3.")
        if not (self.context_scale >= 0):
            raise NRPInputError(f"context_scale must be >= 0, got {self.context_scale}. Fix: use 0.05, or 0 to disable.")
        if not (0 <= self.dp_tolerance < 1) or not (0 < self.overlap <= 1) or not (self.side_margin >= 1):
            raise NRPInputError("dp_tolerance must lie in [0, 1) and overlap in (0, 1]. Fix: use the defaults 0.1 / 0.3 (side_margin >= 1, default 1.25).")
        for name in ("h", "query_samples", "min_candidates", "min_cluster", "max_rounds", "n_anchors", "link_samples", "max_parts_auto", "extra_clusters"):
            if int(getattr(self, name)) < 1:
                raise NRPInputError(f"{name} must be a positive integer, got {getattr(self, name)}. Fix: see PartsParams.")
        if self.descriptor not in DESCRIPTORS:
            raise NRPInputError(f"unknown descriptor {self.descriptor!r}. Fix: use one of {DESCRIPTORS}.")
        return self

    @classmethod
    def from_kwargs(cls, **kw) -> "PartsParams":
        names = {f.name for f in fields(cls)}
        bad = sorted(set(kw) - names)
        if bad:
            raise NRPInputError(f"unknown parameter(s) {bad} for find_parts. Fix: use some of {sorted(names)}.")
        return cls(**kw).validate()

    def as_dict(self) -> dict:
        return asdict(self)

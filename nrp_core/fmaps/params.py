"""Parameters of the three matching modes: :class:`FullParams`, :class:`PartialParams`,
:class:`PartialToPartialParams` (one frozen, validated dataclass each; :mod:`nrp_core.params`).

``MATCH_PARAMS`` maps a resolved mode name to its dataclass. Unit-area lengths are in
units of ``sqrt(area)`` of the shape named (so they do not depend on the model's scale);
"samples" are farthest-point samples of the vertices.
"""

from __future__ import annotations

from dataclasses import dataclass

from nrp_core.fmaps.shot_seeds import DEFAULT_SEEDS
from nrp_core.params import Params, documented, param

#: SHOT support radii of partial-to-partial matching, fractions of sqrt(max area); their descriptors are concatenated
SHOT_RADII = (0.08, 0.12, 0.2)


@documented
@dataclass(frozen=True)
class FullParams(Params):
    """Parameters of full-to-full matching (:func:`nrp_core.fmaps.full.match_full`); the
    option ``k`` sets ``k_final``."""

    MODE = "full"
    FOR = "full-to-full matching (match_full)"
    BASIS_SIZE = "k_final"

    k_init: int = param(30, "basis functions of the initial functional maps (descriptor solves)", lo=1, integer=True)
    k_final: int = param(
        120, "basis functions of the final functional map (eigenpairs computed per shape)", lo=1, integer=True
    )
    n_samples: int = param(1000, "samples per shape for screening and refinement", lo=1, integer=True)
    w_descr: float = param(1.0, "weight of the descriptor-preservation term of the initial solves", lo=0)
    w_lap: float = param(1e-2, "weight of the Laplacian-commutativity term of the initial solves", lo=0)
    w_orient: float | tuple = param(
        (0.1, 1.0),
        "weight(s) of the orientation term; each weight gives its own pair of "
        "solves (orientation-preserving and -reversing)",
        lo=0,
    )
    n_orient: int = param(
        10, "descriptor functions whose orientation operators enter the orientation term", lo=1, integer=True
    )
    k_coarse: int = param(50, "basis size at which candidates are scored (capped at k_final)", lo=1, integer=True)
    zoomout_step: int = param(1, "basis functions added per ZoomOut iteration while screening", lo=1, integer=True)
    try_flip: bool = param(
        True, "also solve with the orientation-reversing term (the mirror candidate)", choices=(True, False)
    )
    use_rigid_candidate: bool = param(False, "add a rigid-ICP pull-back map as a candidate", choices=(True, False))
    n_sign_seeds: int = param(
        3, "ZoomOut seeds diag(+-1) on this many leading eigenfunctions, all signs (0: none)", lo=0, integer=True
    )
    n_screen: int = param(1000, "samples per shape (a prefix of the samples) used while screening", lo=1, integer=True)
    final_step: int = param(
        2, "basis functions added per ZoomOut iteration of the final refinement", lo=1, integer=True
    )
    w_dcomm: float = param(0.1, "weight of the descriptor-commutativity term (multiplication operators; 0: off)", lo=0)
    refine: str = param(
        "bijective",
        "final refinement: 'bijective' (two-way ZoomOut, each direction the other's inverse) or 'zoomout' (one-way)",
        choices=("bijective", "zoomout"),
    )
    shot_seeds: tuple | None = param(
        DEFAULT_SEEDS,
        "SHOT seed maps as (radius in sqrt(area), basis functions, "
        "kept fraction of matches) triples; None or () for none",
        optional=True,
    )
    k_pre: int = param(20, "basis size of the pre-screen (capped at k_coarse)", lo=1, integer=True)
    prune_ratio: float | None = param(
        5.0,
        "candidates whose pre-screen descriptor residual exceeds this times the best "
        "one's are dropped; None or 0 keeps all",
        lo=0,
        optional=True,
    )
    w_residual: float = param(
        2.0,
        "weight of the relative excess of a candidate's spectral residual over the best "
        "candidate's in the selection score",
        lo=0,
    )
    n_final_samples: int | None = param(
        None,
        "samples per shape for the final refinement only, when above n_samples (None: n_samples)",
        lo=1,
        integer=True,
        optional=True,
    )
    n_coverage: int = param(
        10000,
        "meshes above this many vertices measure coverage on this many random samples and "
        "convert the final map in single precision",
        lo=1,
        integer=True,
    )
    reorient_below: float | None = param(
        -0.3,
        "candidates whose local chirality is below this are re-solved from their "
        "landmarks under orientation preservation (None: off)",
        lo=-1,
        hi=1,
        optional=True,
    )
    n_landmarks: int | tuple = param(
        (6, 8),
        "extremity landmark count(s) of the re-orientation; each count gives its own re-solved candidate",
        lo=0,
        integer=True,
    )
    landmark_tol: float = param(
        0.05, "distance (sqrt(area) of the target) under which two landmark sets count as one", lo=0
    )
    w_shot: float = param(0.0, "weight of the SHOT-agreement shortfall in the selection score", lo=0)
    n_finalists: int = param(
        3, "candidates refined to k_final and compared in the finalists' round, at most", lo=1, integer=True
    )
    finalist_margin: float = param(0.45, "a finalist's selection score lies at most this below the best one's", lo=0)
    finalist_overlap: float = param(0.5, "largest fraction of sample matches two finalists may share", lo=0, hi=1)
    w_final_shot: float = param(3.0, "weight of SHOT agreement in the finalists' score", lo=0)
    elastic: bool = param(
        True, "bend the source onto the target after the spectral map (surfaces only)", choices=(True, False)
    )
    elastic_weight_vertices: int | None = param(
        None,
        "the elastic step's data and anchor weights are those of a mesh with this many vertices "
        "(scaled by this / n above it, so their pull against the ARAP energy does not grow with "
        "the vertex count); None: per vertex",
        lo=50,
        integer=True,
        optional=True,
    )
    w_final_distortion: float = param(
        5.0, "weight of the elastic (ARAP) distortion subtracted from a finalist's score", lo=0
    )
    geodesic_candidate: str = param(
        "ambiguous",
        "when the pose-independent geodesic seeds join: 'ambiguous' (as extra "
        "finalists when several are left), 'always' (as candidates) or 'never'",
        choices=("ambiguous", "always", "never"),
    )


@documented
@dataclass(frozen=True)
class PartialParams(Params):
    """Parameters of part-to-whole matching (:func:`nrp_core.fmaps.partial.match_partial`);
    the option ``k`` sets ``k_whole``. Lengths are in sqrt(area) of the whole."""

    MODE = "partial"
    FOR = "part-to-whole matching (match_partial)"
    BASIS_SIZE = "k_whole"

    k_whole: int = param(80, "basis functions of the whole in the final functional map", lo=1, integer=True)
    k_init_whole: int = param(30, "basis functions of the whole in the initial functional maps", lo=1, integer=True)
    n_samples: int = param(1500, "samples per shape of the rectangular ZoomOut", lo=1, integer=True)
    n_outer: int = param(2, "alternations of the map and region steps", lo=1, integer=True)
    w_descr: float = param(1.0, "weight of the descriptor-preservation term", lo=0)
    w_lap: float = param(1e-2, "weight of the Laplacian-commutativity term", lo=0)
    w_orient: tuple = param(
        (0.1, 1.0), "weights of the orientation term of the WKS candidates (each with both signs)", lo=0
    )
    n_orient: int = param(
        10, "descriptor functions whose orientation operators enter the orientation term", lo=1, integer=True
    )
    k_coarse: int = param(
        50, "basis size to which each initial candidate is refined before the choice", lo=1, integer=True
    )
    reject_factor: float = param(
        4.0, "part vertices whose spectral residual exceeds this times the median get -1", lo=0, lo_open=True
    )
    check_area: bool = param(True, "refuse a source of more than 1.15 times the target's area", choices=(True, False))
    shot_radius: float | None = param(
        0.05, "SHOT support of the candidates (None: WKS candidates only)", lo=0, lo_open=True, optional=True
    )
    shot_k_whole: tuple = param((20, 40), "whole basis sizes of the SHOT candidates", lo=1, integer=True)
    shot_orient: tuple = param(
        (0.1,), "orientation-term weights of the oriented SHOT candidates (each with both signs; () for none)", lo=0
    )
    rigid_candidates: int = param(30, "global rigid placements tried (0: off)", lo=0, integer=True)
    rigid_accept: float = param(
        0.02, "a rigid placement whose trimmed residual is below this replaces the spectral map", lo=0
    )
    rigid_reject: float = param(
        0.15, "after a rigid placement, part vertices farther than this from the whole get -1", lo=0
    )
    select_candidates: bool = param(
        True,
        "score every placement and map by SHOT agreement instead of trusting the best residual",
        choices=(True, False),
    )
    with_p2p: bool = param(True, "add the partial-to-partial map to the candidates", choices=(True, False))
    remap: bool = param(True, "re-map the winner by geodesic distances to its trusted landmarks", choices=(True, False))
    rigid_tight: float = param(0.01, "landmarks where a placement fits within this are trusted by the re-mapping", lo=0)
    n_finalists: int = param(8, "candidates refined before the final choice", lo=1, integer=True)


@documented
@dataclass(frozen=True)
class PartialToPartialParams(Params):
    """Parameters of partial-to-partial matching
    (:func:`nrp_core.fmaps.partial2partial.match_partial2partial`). No functional map is
    solved: the option ``k`` is accepted and has no effect. Lengths are in
    sqrt(max(source area, target area))."""

    MODE = "partial2partial"
    FOR = "partial-to-partial matching (match_partial2partial)"
    BASIS_SIZE_IGNORED = True

    shot_radii: tuple = param(SHOT_RADII, "SHOT support radii; their descriptors are concatenated", lo=0, lo_open=True)
    n_source: int = param(300, "source samples of the sparse matching", lo=1, integer=True)
    n_target: int = param(600, "target samples of the sparse matching", lo=1, integer=True)
    k_candidates: int = param(6, "SHOT candidates per source sample", lo=1, integer=True)
    rho: float = param(0.35, "landmark-distance bandwidth of the dense map's embedding", lo=0, lo_open=True)
    cycle_tol: float = param(
        0.06, "a vertex is in the overlap when its round trip returns within this", lo=0, lo_open=True
    )
    cost_tol: float | None = param(
        0.045, "matching-cost bound of the overlap (None: round trip only)", lo=0, optional=True
    )
    n_refine: int = param(3, "refinement rounds with new landmarks", lo=0, integer=True)
    reach: float | None = param(
        0.15, "largest landmark distance used by the dense map (None: all)", lo=0, optional=True
    )
    n_landmarks: int = param(60, "landmarks per refinement round", lo=1, integer=True)
    min_matches: int = param(4, "fewer consistent matches than this: no overlap", lo=1, integer=True)
    ratios: tuple = param((1.0,), "size ratios (target / source) tried by the sparse matching", lo=0, lo_open=True)


#: the parameter dataclass of each resolved matching mode
MATCH_PARAMS: dict[str, type[Params]] = {
    "full": FullParams,
    "partial": PartialParams,
    "partial2partial": PartialToPartialParams,
}

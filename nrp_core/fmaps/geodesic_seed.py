"""Pose-independent starting maps for the full matcher: SHOT matches kept by geodesic consistency.

The spectral candidates of :mod:`nrp_core.fmaps.full` start from intrinsic information (WKS
solves, ZoomOut sign starts) or from SHOT nearest neighbours projected on a few basis
functions. On some pose pairs all of them end on a half-turn (front and back exchanged
together with left and right: orientation kept, nearly isometric at coarse scale) or on a
partial flip. Sparse matching reaches these pairs from another side: SHOT matches
(right-handed, so not mirror-symmetric) kept only where they preserve geodesic distances to
each other (:func:`nrp_core.fmaps.p2p_sparse.consistent_matches`, several distinct
hypotheses); each hypothesis becomes a dense map by geodesic distances to its matches
(:func:`nrp_core.fmaps.part_remap.geodesic_remap`). A mirrored hypothesis (the left arm's
matches on the right arm are as consistent as the right ones) reverses the orientation of
its dense map (:func:`nrp_core.fmaps.map_orientation.orientation_score`); the hypotheses
that keep it best are returned. These maps are rough but in the right basin; ZoomOut then
sharpens them like any starting map. The right hypothesis need not be the most affine one:
a mirror or a half-turn can rank first by affinity and last by orientation.
"""

from __future__ import annotations

import numpy as np

from nrp_core.fmaps.map_orientation import orientation_score
from nrp_core.fmaps.p2p_sparse import consistent_matches, geodesic_from
from nrp_core.fmaps.part_remap import fill_unmatched, geodesic_remap
from nrp_core.fmaps.shot_seeds import shot_on_samples
from nrp_core.geodesics.fps import farthest_point_samples
from nrp_core.mesh.shape import Shape
from nrp_core.parallel import parallel_map

#: SHOT support radii, fractions of each shape's sqrt(area); their descriptors are concatenated
SEED_SHOT_RADII = (0.08, 0.12, 0.2)


class _SampleGeodesics:
    """Geodesic rows of one shape's farthest-point samples, served for any subset of them
    (other ids are computed)."""

    def __init__(self, shape: Shape, samples: np.ndarray, rows: np.ndarray):
        self.shape = shape
        self.rows = rows  # (len(samples), n_vertices): geodesic_from(shape, samples)
        self.position = np.full(shape.n_vertices, -1, np.int64)
        self.position[samples] = np.arange(samples.size)

    def __call__(self, ids: np.ndarray) -> np.ndarray:
        pos = self.position[np.asarray(ids, np.int64)]
        return self.rows[pos] if (pos >= 0).all() else geodesic_from(self.shape, ids)


def _sample_shot(shape: Shape, samples: np.ndarray, radii: tuple[float, ...]) -> np.ndarray:
    """``(n_vertices, 352 * len(radii)) float64``: multi-radius SHOT on ``samples`` (the
    farthest-point samples :func:`consistent_matches` draws); zero rows elsewhere (never read)."""
    out = np.zeros((shape.n_vertices, 352 * len(radii)))
    out[samples] = np.hstack([shot_on_samples(shape, samples, r) for r in radii])
    return out


def geodesic_seed_maps(
    source: Shape,
    target: Shape,
    *,
    n_hypotheses: int = 4,
    n_seeds: int = 2,
    min_orientation: float = 0.5,
    n_source: int = 300,
    n_target: int = 600,
    k_candidates: int = 6,
    min_matches: int = 20,
) -> list[np.ndarray]:
    """Up to ``n_seeds`` complete source -> target vertex maps ``(n_source_internal,) int64``.

    ``n_hypotheses`` distinct consistent match sets (at least ``min_matches`` matches each)
    are made dense; those whose orientation score reaches ``min_orientation`` are returned,
    best orientation first. Sizes may differ: SHOT supports and geodesic tolerances are taken
    relative to each shape's sqrt(area). Surfaces only (SHOT and geodesics need faces); an
    empty list when nothing qualifies.
    """
    if source.is_point_cloud or target.is_point_cloud:
        return []
    qs = farthest_point_samples(source.vertices, min(n_source, source.n_vertices), seed=0)
    qt = farthest_point_samples(target.vertices, min(n_target, target.n_vertices), seed=0)
    s_chunks, t_chunks = (np.array_split(q, max(1, q.size // 150)) for q in (qs, qt))
    rows = parallel_map(
        lambda job: geodesic_from(*job), [(source, c) for c in s_chunks] + [(target, c) for c in t_chunks]
    )
    geo_s = _SampleGeodesics(source, qs, np.vstack(rows[: len(s_chunks)]))  # Dijkstra rows, computed in threads
    geo_t = _SampleGeodesics(target, qt, np.vstack(rows[len(s_chunks) :]))

    def distances(shape, ids):  # by identity, so a shape matched to itself still gets its own rows
        return (geo_s if shape is source else geo_t)(ids)

    ratio = float(np.sqrt(source.area / target.area))  # target lengths -> source lengths
    hyps = consistent_matches(
        source,
        target,
        _sample_shot(source, qs, SEED_SHOT_RADII),
        _sample_shot(target, qt, SEED_SHOT_RADII),
        n_source=n_source,
        n_target=n_target,
        k_candidates=k_candidates,
        n_hypotheses=n_hypotheses,
        ratios=(ratio,),
        sample_geodesics=(geo_s.rows, geo_t.rows),
    )
    hyps = hyps if isinstance(hyps, list) else [hyps]

    def first_pass(h):  # one pass from the matches themselves (sample rows, no new geodesics) ...
        T = np.full(source.n_vertices, -1, np.int64)
        T[h.src] = h.tgt
        trusted = T >= 0
        T = geodesic_remap(
            source,
            target,
            fill_unmatched(source, T),
            trusted,
            scale=1.0 / ratio,
            min_trusted=min_matches,
            n_pass=1,
            distances=distances,
        )
        return orientation_score(source, target, T)[0], T

    scored = parallel_map(first_pass, [h for h in hyps if h.src.size >= min_matches])
    maps = sorted([m for m in scored if m[0] >= min_orientation], key=lambda m: -m[0])
    everywhere = np.ones(source.n_vertices, bool)  # ... then landmarks spread over the whole source
    return parallel_map(
        lambda m: geodesic_remap(source, target, m[1], everywhere, scale=1.0 / ratio, n_pass=1), maps[:n_seeds]
    )

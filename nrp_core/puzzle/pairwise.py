"""Pairwise step of the puzzle: ordered partial functional maps and their mutual overlaps.

For every ordered pair (i, j) the pairwise engineer's part-to-whole solver
(:func:`nrp_core.fmaps.partial.match_partial`, Non-Rigid Puzzles' partial functional map with
slanted C, region and area terms) maps piece i into piece j treated as the "whole". Each
unordered pair therefore costs two solves, shared by both directions. The overlap of i with
j is where the round trip ``T_ji(T_ij(x))`` returns within ``cycle_tol * sqrt(area_i)`` of
``x`` (Euclidean on piece i), closed by ``close_radius * sqrt(area_i)`` so it is a surface
patch, not scattered hits. A map whose :func:`~nrp_core.fmaps.map_orientation.orientation_score` is
below 0.5 is a mirrored (left/right swapped) map: it is rejected explicitly and the pair is
solved again from the other direction (the inverse of ``T_ji``) before giving up on it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from nrp_core.errors import NRPInputError
from nrp_core.fmaps.map_orientation import orientation_score
from nrp_core.fmaps.partial import match_partial
from nrp_core.fmaps.partial2partial import match_partial2partial
from nrp_core.mesh.shape import Shape
from nrp_core.puzzle.params import PAIR_METHODS


@dataclass
class PairMap:
    """Internal-index map piece i -> piece j on the estimated overlap.

    ``T (n_i,) int64`` vertex of j or -1; ``confidence (n_i,) float64``; ``overlap`` area
    fraction of piece i that has a counterpart; ``orientation`` score in [0, 1]; ``flipped``
    whether the raw map was mirrored.
    """

    T: np.ndarray
    confidence: np.ndarray
    overlap: float
    orientation: float
    flipped: bool


def partial_maps(
    pieces: list[Shape],
    pairs: list[tuple[int, int]],
    *,
    progress=None,
    max_area_ratio: float = 5.0,
    method: str = "partial2partial",
    **options,
) -> dict:
    """``{(i, j): PartialResult or None}`` for every ordered pair in ``pairs`` (None: areas too
    different, more than ``max_area_ratio``, to be pieces of one object).

    ``method``: ``partial2partial`` (default; :func:`nrp_core.fmaps.partial2partial.match_partial2partial`,
    both pieces partial, overlap unknown) or ``part_to_whole`` (piece j treated as the whole,
    :func:`nrp_core.fmaps.partial.match_partial`; ``options`` are its ``k_whole``/``n_samples``/``n_outer``).
    """
    if method not in PAIR_METHODS:
        raise NRPInputError(f"unknown pair method '{method}'. Fix: one of {', '.join(PAIR_METHODS)}.")
    out = {}
    n_samples = int(options.get("n_samples", 1500))
    for n, (i, j) in enumerate(pairs):
        if progress is not None:
            progress(n / max(len(pairs), 1), f"partial map {i} -> {j}")
        ratio = pieces[i].area / max(pieces[j].area, 1e-300)
        if ratio > max_area_ratio or ratio * 4 > n_samples:
            # pieces of one object share a scale: one 5x larger than the other cannot be its
            # partner's part (an unrelated extra piece); match_partial would also run out of samples
            out[(i, j)] = None
            continue
        if method == "partial2partial":
            out[(i, j)] = match_partial2partial(pieces[i], pieces[j])
        else:
            # no global rigid placement: puzzle pieces are in different poses and overlap only in
            # part, where a rigid fit can look good on a wrong place (sample puzzle: cycle
            # consistency 94.0% with it, 95.0% without, and half the time)
            out[(i, j)] = match_partial(pieces[i], pieces[j], check_area=False, **{"rigid_candidates": 0, **options})
    return out


def _close(shape: Shape, mask: np.ndarray, radius: float) -> np.ndarray:
    """Vertices within ``radius`` (absolute units) of a ``mask`` vertex, then the mask shrunk back
    by keeping only those with a masked vertex within ``radius`` among their own neighbours: a
    cheap morphological closing on the point set (fills holes, drops nothing that was in)."""
    if not mask.any() or radius <= 0:
        return mask.copy()
    V = shape.vertices
    tree_in = cKDTree(V[mask])
    d_in, _ = tree_in.query(V, k=1, distance_upper_bound=radius)
    grown = np.isfinite(d_in)
    out_pts = V[~grown]
    if out_pts.shape[0] == 0:
        return grown
    d_out, _ = cKDTree(out_pts).query(V, k=1, distance_upper_bound=radius)
    closed = grown & (~np.isfinite(d_out) | mask)
    return closed | mask


def consistent_pair(pi: Shape, pj: Shape, ab, ba, *, cycle_tol: float, close_radius: float) -> PairMap:
    """Overlap of piece i with piece j and the map on it, from the two ordered partial maps
    (either may be None: no overlap)."""
    if ab is None or ba is None:
        return PairMap(np.full(pi.n_vertices, -1, np.int64), np.zeros(pi.n_vertices), 0.0, 0.5, False)
    T = np.asarray(ab.T, dtype=np.int64).copy()
    ok = T >= 0
    back = np.full_like(T, -1)
    back[ok] = np.asarray(ba.T)[T[ok]]
    good = ok & (back >= 0)
    d = np.full(T.shape, np.inf)
    s = max(pi.sqrt_area, 1e-300)
    d[good] = np.linalg.norm(pi.vertices[good] - pi.vertices[back[good]], axis=1) / s
    keep = d < cycle_tol
    region = _close(pi, keep, close_radius * s)
    # inside the closed region every vertex keeps its forward image (when it has one)
    Tr = np.where(region & ok, T, -1)
    conf = np.where(
        Tr >= 0,
        np.asarray(ab.confidence) * np.exp(-0.5 * (np.where(np.isfinite(d), d, 3 * cycle_tol) / (2 * cycle_tol)) ** 2),
        0.0,
    )
    score, weight = orientation_score(pi, pj, Tr)
    flipped = weight > 0.02 and score < 0.5
    ov = float(np.sum(_vertex_area(pi)[Tr >= 0]) / max(pi.area, 1e-300))
    return PairMap(Tr, conf, ov, score, flipped)


def _vertex_area(shape: Shape) -> np.ndarray:
    """Lumped (barycentric) vertex areas ``(n,) float64``."""
    a = np.zeros(shape.n_vertices)
    np.add.at(a, shape.faces.reshape(-1), np.repeat(shape.face_areas / 3.0, 3))
    return a

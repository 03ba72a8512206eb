"""Deterministic incomplete scans: planar cuts and holes removing a given fraction of a mesh.

``cut``: every vertex beyond a plane of random (seeded) normal, placed at the quantile
that removes ``fraction`` of the vertices. ``holes``: 1-3 seeded random centres; the
vertices closest (Euclidean) to their nearest centre are removed up to ``fraction``.
Then only faces whose three corners survive are kept, and only the largest
face-connected component, so the result is one piece; the fraction actually removed
is reported (it is at least the requested one).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from nrp_core.errors import NRPInputError
from nrp_core.mesh import make_shape
from nrp_core.mesh.shape import Shape


@dataclass(frozen=True)
class IncompleteScan:
    """``shape`` (the piece), ``kept`` ``(n_piece,) int64``: the full shape's vertex of each piece vertex."""

    shape: Shape
    kept: np.ndarray
    kind: str
    fraction_requested: float
    fraction_removed: float


def _removed_mask(v: np.ndarray, fraction: float, kind: str, rng: np.random.Generator) -> np.ndarray:
    n = v.shape[0]
    if kind == "cut":
        d = rng.normal(size=3)
        s = v @ (d / np.linalg.norm(d))
        return s > np.quantile(s, 1.0 - fraction)
    if kind == "holes":
        c = v[rng.choice(n, int(rng.integers(1, 4)), replace=False)]
        dist = np.min(np.linalg.norm(v[:, None, :] - c[None, :, :], axis=2), axis=1)
        return dist < np.quantile(dist, fraction)
    raise NRPInputError(f"unknown incompleteness kind '{kind}'. Fix: 'cut' or 'holes'.")


def _largest_piece(faces: np.ndarray, n: int) -> np.ndarray:
    """The faces of the largest face-connected component (faces sharing a vertex)."""
    nf = faces.shape[0]
    if nf == 0:
        raise NRPInputError("the cut removed every face. Fix: ask for a smaller fraction.")
    inc = sp.csr_matrix((np.ones(3 * nf), (np.repeat(np.arange(nf), 3), faces.ravel())), shape=(nf, n))
    _, lab = connected_components(inc @ inc.T, directed=False)
    return faces[lab == np.argmax(np.bincount(lab))]


def make_incomplete(shape: Shape, fraction: float, kind: str = "cut", seed: int = 0) -> IncompleteScan:
    """Remove ``fraction`` (0-0.9) of ``shape``'s vertices by a cut or holes (see module doc), deterministic in ``seed``."""
    if not (0.0 <= fraction < 0.9):
        raise NRPInputError(f"fraction must be in [0, 0.9), got {fraction}. Fix: e.g. 0.25.")
    shape.require_faces("making an incomplete scan")
    v, f = shape.vertices, shape.faces

    def attempt(q: float) -> tuple[np.ndarray, float]:
        gone = _removed_mask(v, q, kind, np.random.default_rng(seed))
        fc = _largest_piece(f[~np.any(gone[f], axis=1)], v.shape[0])
        return fc, 1.0 - np.unique(fc).size / v.shape[0]

    faces, removed = attempt(fraction)
    lo, hi = 0.0, fraction
    for _ in range(12):  # the largest-component step can remove more: bisect the request until it fits
        if removed <= fraction + 0.02:
            break
        q = 0.5 * (lo + hi)
        fc, rm = attempt(q)
        if rm > fraction + 0.02:
            hi = q
        else:
            lo = q
            if rm >= fraction - 0.02:
                faces, removed = fc, rm
                break
        if hi - lo < 1e-3:
            faces, removed = attempt(lo)
            break
    kept = np.unique(faces)
    remap = np.full(v.shape[0], -1, dtype=np.int64)
    remap[kept] = np.arange(kept.size)
    piece = make_shape(v[kept], remap[faces], name=f"{shape.name}:{kind}{fraction:.2f}")
    # make_shape keeps the given order for a clean piece; map piece originals -> full-shape internal ids
    kept_full = shape.internal_to_original[kept] if shape.internal_to_original is not None else kept
    return IncompleteScan(
        piece, np.asarray(kept_full, dtype=np.int64), kind, float(fraction), 1.0 - kept.size / v.shape[0]
    )


def benchmark_schedule(n_shapes: int) -> list[tuple[float, str, int]]:
    """``(fraction, kind, seed)`` per test shape: fractions spread over 0.10-0.40, cuts and holes alternating."""
    return [
        (round(0.10 + 0.30 * ((7 * j) % 10) / 9.0, 3), "cut" if j % 2 == 0 else "holes", j) for j in range(n_shapes)
    ]


def training_schedule(n_shapes: int, copies: int = 1, seed: int = 1000) -> list[tuple[int, float, str, int]]:
    """``(shape index, fraction, kind, seed)`` of ``copies`` incomplete versions per training shape.

    Fractions uniform in 0.10-0.45 from ``seed``; kinds alternate cut/holes; the maker's seeds
    start at ``seed`` so they never equal :func:`benchmark_schedule`'s (0-19) on test shapes.
    """
    rng = np.random.default_rng(seed)
    out = []
    for c in range(int(copies)):
        for j in range(int(n_shapes)):
            q = len(out)
            out.append((j, round(float(rng.uniform(0.10, 0.45)), 3), "cut" if (j + c) % 2 == 0 else "holes", seed + q))
    return out

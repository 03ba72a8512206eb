"""Geodesic distance-distribution descriptor: per vertex, quantiles of its distances to the surface.

Definition
----------
``L`` landmarks are taken by geodesic farthest-point sampling (starting at vertex 0), which
spreads them evenly over the surface; each landmark ``l`` gets the weight ``w_l`` =
area of its geodesic Voronoi cell (sum of lumped vertex areas nearest to it) / total
area. For a vertex ``x`` the distances ``d(x, l)`` (heat method, by symmetry one solve
per landmark) with weights ``w_l`` approximate the area-weighted distribution of
geodesic distances from ``x`` to every point of the surface. The descriptor is that
distribution's quantiles at levels ``1/q, 2/q, ..., 1`` (linearly interpolated between
landmarks placed at the midpoints of their weight in the CDF, so the descriptor varies
smoothly over the surface; the last one is close to the eccentricity) plus its mean,
all divided by ``sqrt(area)``.

Output ``(n, q + 1) float64``, unitless. Invariances: rigid motions exactly (intrinsic
distances, landmark choice independent of pose), uniform scale exactly after the
``sqrt(area)`` normalisation, near-isometric deformation approximately (geodesics
change little under bending). On mirror-symmetric meshes FPS ties may flip the landmark
set between poses, which perturbs the descriptor more with fewer landmarks. It does not
depend on vertex order beyond the first landmark. It is a global descriptor: on partial
shapes (cuts, holes) the distribution changes, so weight it low for partial matching.
Cost: ``L`` heat solves and ``L * n * 4`` bytes for the fields.
"""

from __future__ import annotations

import os

import numpy as np

from nrp_core.cache import DiskCache, as_disk_cache, content_key
from nrp_core.errors import NRPInputError
from nrp_core.geodesics.fps import fps_with_fields
from nrp_core.mesh.areas import vertex_areas
from nrp_core.mesh.shape import Shape

ALGORITHM_VERSION = 1


def geodesic_descriptor(
    shape: Shape,
    n_landmarks: int = 64,
    n_quantiles: int = 16,
    *,
    seed: int = 0,
    t_factor: float = 1.0,
    cache: DiskCache | str | os.PathLike | bool | None = None,
) -> np.ndarray:
    """``(n, n_quantiles + 1) float64`` geodesic distance-distribution descriptor.

    Columns: quantiles at levels ``(1..n_quantiles)/n_quantiles`` then the weighted mean,
    in units of ``sqrt(area)``. See the module doc for the definition and invariances.
    Memoised on the shape per parameters, and stored in the content-keyed disk cache
    (``cache``: None/True = the per-user cache, a directory, a DiskCache, or False).
    """
    shape.require_faces("the geodesic descriptor")
    if int(n_quantiles) < 1:
        raise NRPInputError(f"n_quantiles must be >= 1, got {n_quantiles}. Fix: use e.g. 16.")
    L = min(int(n_landmarks), shape.n_vertices)
    if L < 2:
        raise NRPInputError(f"n_landmarks must be >= 2, got {n_landmarks}. Fix: use e.g. 64.")
    key = f"geodesic_descriptor:{L}:{int(n_quantiles)}:{int(seed)}:{float(t_factor)!r}"
    if key in shape._memo:
        return shape._memo[key]

    q = int(n_quantiles)
    ckey = content_key(
        "geodesic_descriptor",
        {"vertices": shape.vertices, "faces": shape.faces},
        {"landmarks": L, "quantiles": q, "seed": int(seed), "t_factor": float(t_factor), "version": ALGORITHM_VERSION},
    )

    def compute() -> dict[str, np.ndarray]:
        _, _, fields = fps_with_fields(shape, L, seed, "geodesic", keep_fields=True, t_factor=t_factor)
        fields = fields.T  # (n, L) float32: distance of every vertex to every landmark
        finite = np.isfinite(fields)
        # landmark weights: area of each landmark's Voronoi cell
        owner = np.argmin(np.where(finite, fields, np.inf), axis=1)
        w = np.bincount(owner, weights=vertex_areas(shape), minlength=L)
        w = w / w.sum()

        # unreachable landmarks (other components) are dropped per vertex
        ww = np.where(finite, w[None, :], 0.0)
        ww /= np.maximum(ww.sum(axis=1, keepdims=True), 1e-300)
        dist = np.where(finite, fields, 0.0).astype(np.float64)
        order = np.argsort(np.where(finite, fields, np.inf), axis=1, kind="stable")
        ds = np.take_along_axis(dist, order, axis=1)
        finite_sorted = np.take_along_axis(finite, order, axis=1)
        wsorted = np.take_along_axis(ww, order, axis=1)
        mid = np.cumsum(wsorted, axis=1) - 0.5 * wsorted  # CDF at each landmark's mid-weight

        out = np.empty((shape.n_vertices, q + 1))
        rows = np.arange(shape.n_vertices)
        n_ok = finite.sum(axis=1)
        for j, level in enumerate(np.arange(1, q + 1) / q):  # loop over quantile levels, not vertices
            # linear interpolation of the weighted quantile between neighbouring landmarks
            hi = np.clip(np.sum((mid < level) & finite_sorted, axis=1), 1, np.maximum(n_ok - 1, 1))
            lo = hi - 1
            m_lo, m_hi = mid[rows, lo], mid[rows, hi]
            frac = np.clip((level - m_lo) / np.maximum(m_hi - m_lo, 1e-300), 0.0, 1.0)
            out[:, j] = ds[rows, lo] + frac * (ds[rows, hi] - ds[rows, lo])
        out[:, q] = np.sum(ww * dist, axis=1)
        out /= shape.sqrt_area
        return {"descriptor": out}

    arrays, _ = as_disk_cache(cache).get_or_compute("geodesic_descriptor", ckey, compute, ("descriptor",))
    out = np.asarray(arrays["descriptor"], dtype=np.float64)
    if out.shape != (shape.n_vertices, q + 1):  # foreign or stale entry
        out = compute()["descriptor"]
    shape._memo[key] = out
    return out

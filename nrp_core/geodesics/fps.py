"""Farthest-point sampling (FPS), Euclidean or geodesic, deterministic given the seed.

Each step is one vectorised ``O(n)`` update of the running distance-to-sample field
(plus one heat solve for the geodesic metric), so ``k`` samples cost ``O(k n)``.
Ties are broken towards the smallest vertex id (``np.argmax``), so the result depends
only on the geometry, ``k`` and ``seed``.
"""

from __future__ import annotations

import numpy as np

from nrp_core.errors import NRPInputError
from nrp_core.geodesics.heat import check_sources, heat_geodesics
from nrp_core.mesh.shape import Shape

METRICS = ("euclidean", "geodesic")


def _check_k(shape: Shape, k: object) -> int:
    try:
        k_int = int(k)
    except (TypeError, ValueError) as exc:
        raise NRPInputError(f"the number of samples k must be an integer, got {k!r}. Fix: pass e.g. k=100.") from exc
    if k_int < 1 or k_int > shape.n_vertices:
        raise NRPInputError(
            f"cannot take k={k_int} samples from '{shape.name}' with {shape.n_vertices} vertices. "
            f"Fix: choose 1 <= k <= {shape.n_vertices}."
        )
    return k_int


def fps_with_fields(
    shape: Shape, k: int, seed: int = 0, metric: str = "euclidean", *, keep_fields: bool = False, **heat_kw
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """FPS that can also return every sample's distance field.

    Returns ``(samples (k,) int64, radii (k,) float64, fields (k, n) float32 or None)``.
    ``radii[j]`` is the covering radius of the first ``j + 1`` samples (the largest
    distance from any vertex to its nearest sample; model units), non-increasing.
    ``fields[j]`` (only with ``keep_fields``) is the distance of every vertex to sample
    ``j``: ``k * n * 4`` bytes. ``heat_kw`` go to :func:`heat_geodesics`.
    """
    if metric not in METRICS:
        raise NRPInputError(f"unknown FPS metric {metric!r}. Fix: use one of {METRICS}.")
    k = _check_k(shape, k)
    seed = int(check_sources(shape, seed, "seed")[0])
    n = shape.n_vertices
    if metric == "geodesic":
        solver = heat_geodesics(shape, **heat_kw)

        def field(i: int) -> np.ndarray:
            return solver.distances(i)

    else:
        v = shape.vertices

        def field(i: int) -> np.ndarray:
            return np.sqrt(np.sum((v - v[i]) ** 2, axis=1))

    samples = np.empty(k, dtype=np.int64)
    radii = np.empty(k, dtype=np.float64)
    fields = np.empty((k, n), dtype=np.float32) if keep_fields else None
    mind = np.full(n, np.inf)
    cur = seed
    for j in range(k):
        samples[j] = cur
        fj = field(cur)
        if fields is not None:
            fields[j] = fj
        np.minimum(mind, fj, out=mind)
        mind[cur] = 0.0
        cur = int(np.argmax(mind))
        radii[j] = mind[cur]
    return samples, radii, fields


def farthest_point_sampling(
    shape: Shape,
    k: int,
    seed: int = 0,
    metric: str = "euclidean",
    *,
    return_radii: bool = False,
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """``k`` well-spread vertices: ``(k,) int64`` internal ids, ``samples[0] == seed``.

    ``metric='euclidean'`` uses straight-line distance (fast, ~1 ms per sample at 100k);
    ``'geodesic'`` uses heat-method distances (one heat solve per sample), which avoids
    sampling both sides of a thin gap. Unreachable components count as infinitely far,
    so the geodesic variant visits every component once k is large enough.
    With ``return_radii`` also returns the ``(k,) float64`` covering radii (see
    :func:`fps_with_fields`).
    """
    samples, radii, _ = fps_with_fields(shape, k, seed, metric)
    return (samples, radii) if return_radii else samples

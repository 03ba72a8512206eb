"""Farthest-point sampling (FPS): the package's one sampler, over any distance.

Each step adds the point farthest from the samples taken so far: a running
distance-to-the-samples field is lowered by one vectorised ``O(n)`` distance field per
sample (one heat solve for the geodesic metric), so ``k`` samples cost ``O(k n)``. Ties are
broken towards the smallest index (``np.argmax``), so the samples depend only on the
distances, ``k`` and the first sample.

- :func:`farthest_point_order`: the loop itself, over any distance field;
- :func:`farthest_point_samples`: Euclidean FPS of the rows of an ``(N, d)`` array (vertex
  positions or any embedding);
- :func:`farthest_point_sampling` and :func:`fps_with_fields`: FPS of a mesh's vertices,
  Euclidean or geodesic, with checked arguments, covering radii and distance fields.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from nrp_core.errors import NRPInputError
from nrp_core.geodesics.heat import check_sources, heat_geodesics
from nrp_core.mesh.shape import Shape
from nrp_core.progress import tick

METRICS = ("euclidean", "geodesic")

#: ``field(i) -> (n,)`` distances of every point to point ``i`` (0 at ``i``).
DistanceField = Callable[[int], np.ndarray]


def euclidean_field(points: np.ndarray) -> DistanceField:
    """Straight-line distances to row ``i`` of ``points (N, d)``: ``(N,)``, in the points' dtype and units."""

    def field(i: int) -> np.ndarray:
        return np.linalg.norm(points - points[i], axis=1)

    return field


def squared_euclidean_field(points: np.ndarray) -> DistanceField:
    """Squared straight-line distances to row ``i`` of ``points (N, d)``: ``(N,)``, units squared.

    The same order as :func:`euclidean_field` except where two distances differ by less than
    the rounding of a square root: near-ties that the square root would merge stay apart."""

    def field(i: int) -> np.ndarray:
        d = points - points[i]
        return np.einsum("ij,ij->i", d, d)

    return field


def farthest_point_order(
    field: DistanceField, n_points: int, k: int, first: int, *, keep_fields: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The FPS loop: ``k`` samples among ``n_points`` points, starting at point ``first``.

    Sample ``j + 1`` is the point of largest distance to samples ``0..j`` (the smallest index
    among equals), distances given by ``field``. Returns ``(samples (k,) int64, radii (k,)
    float64, fields (k, n_points) float32 or None)``: ``radii[j]`` is the covering radius of the
    first ``j + 1`` samples (the largest distance of any point to its nearest sample, i.e. the
    next sample's distance; non-increasing; 0 once every point coincides with a sample, after
    which the samples repeat); ``fields[j]`` (only with ``keep_fields``) is
    ``field(samples[j])``, ``k * n_points * 4`` bytes."""
    samples = np.empty(k, dtype=np.int64)
    radii = np.empty(k, dtype=np.float64)
    fields = np.empty((k, n_points), dtype=np.float32) if keep_fields else None
    mind = np.full(n_points, np.inf)
    cur = int(first)
    for j in range(k):
        samples[j] = cur
        fj = field(cur)
        if fields is not None:
            fields[j] = fj
        np.minimum(mind, fj, out=mind)
        mind[cur] = 0.0
        cur = int(np.argmax(mind))
        radii[j] = mind[cur]
        if j % 64 == 63:
            tick()
    return samples, radii, fields


def farthest_point_samples(points: np.ndarray, n: int, seed: int = 0) -> np.ndarray:
    """``(min(n, N),) int64`` row indices of Euclidean farthest-point samples of ``points (N, d)``.

    The first sample is row ``seed % N``; ``n >= N`` gives every row in order (``arange(N)``)."""
    points = np.asarray(points)
    N = points.shape[0]
    if n >= N:
        return np.arange(N, dtype=np.int64)
    return farthest_point_order(euclidean_field(points), N, int(n), seed % N)[0]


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
    """FPS of the vertices of ``shape`` that can also return every sample's distance field.

    Returns ``(samples (k,) int64, radii (k,) float64, fields (k, n) float32 or None)``, see
    :func:`farthest_point_order`; ``samples[0] == seed``; radii in model units.
    ``heat_kw`` go to :func:`heat_geodesics`.
    """
    if metric not in METRICS:
        raise NRPInputError(f"unknown FPS metric {metric!r}. Fix: use one of {METRICS}.")
    k = _check_k(shape, k)
    seed = int(check_sources(shape, seed, "seed")[0])
    if metric == "geodesic":
        field = heat_geodesics(shape, **heat_kw).distances
    else:
        field = euclidean_field(shape.vertices)
    return farthest_point_order(field, shape.n_vertices, k, seed, keep_fields=keep_fields)


def farthest_point_sampling(
    shape: Shape,
    k: int,
    seed: int = 0,
    metric: str = "euclidean",
    *,
    return_radii: bool = False,
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """``k`` well-spread vertices: ``(k,) int64`` internal ids, ``samples[0] == seed``.

    ``metric='euclidean'`` uses straight-line distance (one ``O(n)`` update per sample);
    ``'geodesic'`` uses heat-method distances (one heat solve per sample), which avoids
    sampling both sides of a thin gap. Unreachable components count as infinitely far,
    so the geodesic variant visits every component once k is large enough.
    With ``return_radii`` also returns the ``(k,) float64`` covering radii (see
    :func:`fps_with_fields`).
    """
    samples, radii, _ = fps_with_fields(shape, k, seed, metric)
    return (samples, radii) if return_radii else samples

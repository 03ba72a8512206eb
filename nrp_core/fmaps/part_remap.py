"""Part -> whole maps that follow the part's pose: landmark-geodesic re-mapping.

A rigid placement of a scan cut on a template is right where the two are in the same pose
(the torso) and wrong on a limb bent differently: there its nearest points lie on the
template's limb in the template's pose, or on the wrong limb. Geodesic distances do not
change when a limb bends. :func:`geodesic_remap` keeps the placement's images only at
landmarks where the placement fits tightly, and maps every part vertex to the whole vertex
whose geodesic distances to the landmarks' images match its own distances to the landmarks
(near landmarks weighted more, :func:`nrp_core.fmaps.p2p_dense.weighted_nearest`). A second
pass takes farthest-point landmarks over the whole part with the first pass's images. A
placement that is already right stays right.

:func:`fill_unmatched` completes a map with -1 rows (a partial-to-partial map used as a
part -> whole candidate) and :func:`map_scale` estimates the part -> whole size ratio of a map.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from nrp_core.errors import NRPInputError
from nrp_core.fmaps.p2p_dense import weighted_nearest
from nrp_core.fmaps.p2p_sparse import geodesic_from
from nrp_core.geodesics.fps import farthest_point_samples
from nrp_core.mesh.shape import Shape


def fill_unmatched(part: Shape, T: np.ndarray) -> np.ndarray:
    """``T (n_part,) int64`` with -1 rows -> a complete map: each unmatched vertex takes the
    image of the Euclidean-nearest matched part vertex. Raises when nothing is matched."""
    T = np.asarray(T, dtype=np.int64).copy()
    ok = np.flatnonzero(T >= 0)
    if ok.size == 0:
        raise NRPInputError("the map matches no vertex, so it cannot be completed. Fix: check that the shapes overlap.")
    miss = np.flatnonzero(T < 0)
    if miss.size:
        T[miss] = T[ok[cKDTree(part.vertices[ok]).query(part.vertices[miss])[1]]]
    return T


def map_scale(part: Shape, whole: Shape, T: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Part -> whole size ratio of the map ``T (n_part,)`` (matched rows, or ``mask (n_part,) bool``):
    the RMS spread of the images about their centroid over that of the part vertices."""
    rows = np.flatnonzero(T >= 0) if mask is None else np.flatnonzero(mask & (T >= 0))
    X = part.vertices[rows]
    Y = whole.vertices[T[rows]]
    sx = np.sqrt(np.mean(np.sum((X - X.mean(0)) ** 2, axis=1)))
    sy = np.sqrt(np.mean(np.sum((Y - Y.mean(0)) ** 2, axis=1)))
    return float(sy / max(sx, 1e-300))


def geodesic_remap(
    part: Shape,
    whole: Shape,
    T: np.ndarray,
    trusted: np.ndarray,
    *,
    scale: float = 1.0,
    n_landmarks: int = 60,
    n_pass: int = 2,
    rho: float = 0.35,
    min_trusted: int = 20,
    distances=geodesic_from,
) -> np.ndarray:
    """Re-map every part vertex by geodesic distances to landmarks; see the module docstring.

    ``T (n_part,) int64``: a complete part -> whole map (internal ids); ``trusted (n_part,) bool``:
    where it may be believed (e.g. a tight rigid fit); fewer than ``min_trusted`` trusted
    vertices: the map is returned unchanged. ``scale``: whole units per part unit; ``rho``
    (fraction of the whole's sqrt(area)): the landmark weights' fall-off. Returns the new
    ``(n_part,) int64`` map. ``distances(shape, ids) -> (len(ids), n_vertices)``: the geodesic
    distance rows (default :func:`~nrp_core.fmaps.p2p_sparse.geodesic_from`; a caller holding
    some rows already can serve them from a cache).
    """
    T = np.asarray(T, dtype=np.int64)
    trusted = np.asarray(trusted, dtype=bool)
    if T.shape != (part.n_vertices,) or (T < 0).any():
        raise NRPInputError(
            "geodesic re-mapping needs a complete part -> whole map. Fix: complete it with fill_unmatched."
        )
    idx = np.flatnonzero(trusted)
    if idx.size < min_trusted:
        return T
    rho_part = rho * whole.sqrt_area / max(scale, 1e-300)
    for p in range(n_pass):
        pool = idx if p == 0 else np.arange(part.n_vertices)
        pick = pool[farthest_point_samples(part.vertices[pool], min(n_landmarks, pool.size))]
        A = distances(part, pick).T  # (n_part, L), part units
        B = distances(whole, T[pick]).T / scale  # (n_whole, L), in part units
        T, _ = weighted_nearest(A, B, rho_part, dtype=np.float32)
    return T.astype(np.int64)

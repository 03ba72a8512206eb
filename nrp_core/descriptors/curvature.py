"""Per-vertex Gaussian and mean curvature, optionally scale-free.

- Gaussian curvature ``K``: the angle defect ``2 pi - sum of corner angles`` (libigl
  ``gaussian_curvature``; ``pi - sum`` on boundary vertices) divided by the vertex's
  Voronoi area, in 1 / model units^2.
- Mean curvature ``H = (k1 + k2) / 2``: from the cotangent mean-curvature normal
  ``H n = -1/2 Delta x = 1/2 M^{-1} S x`` (Meyer et al. 2003), signed by the
  vertex normal of the face winding (positive on a sphere whose faces wind
  counter-clockwise seen from outside), in 1 / model units. On boundary vertices
  the cotangent formula is not a curvature (it carries the boundary's geodesic
  curvature); those rows are replaced by the mean of their interior neighbours.

Scale-free (default): ``K * A`` and ``H * sqrt(A)`` with ``A`` the total area, so the
values are those of the unit-area shape (invariant under rigid motion and uniform
scaling). On a sphere of radius ``r``: ``K = 1 / r^2``, ``H = 1 / r`` before
normalisation and ``K A = 4 pi``, ``H sqrt(A) = 2 sqrt(pi)`` after.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from nrp_core.errors import NRPInputError
from nrp_core.mesh.shape import Shape

KINDS = ("gaussian", "mean", "both")


def _voronoi_mass(shape: Shape) -> np.ndarray:
    import igl

    key = "voronoi_mass"
    if key not in shape._memo:
        m = np.asarray(igl.massmatrix(shape.vertices, shape.faces, igl.MASSMATRIX_TYPE_VORONOI).diagonal()).ravel()
        shape._memo[key] = np.maximum(m, 1e-300)
    return shape._memo[key]


def gaussian_curvature(shape: Shape, *, scale_free: bool = True) -> np.ndarray:
    """``(n,) float64`` Gaussian curvature (``K A`` when ``scale_free``)."""
    import igl

    shape.require_faces("Gaussian curvature")
    K = np.asarray(igl.gaussian_curvature(shape.vertices, shape.faces), dtype=np.float64) / _voronoi_mass(shape)
    return K * shape.area if scale_free else K


def mean_curvature(shape: Shape, *, scale_free: bool = True) -> np.ndarray:
    """``(n,) float64`` signed mean curvature (``H sqrt(A)`` when ``scale_free``)."""
    import igl

    shape.require_faces("mean curvature")
    v, f = shape.vertices, shape.faces
    S = -igl.cotmatrix(v, f)
    hn = 0.5 * (S @ v) / _voronoi_mass(shape)[:, None]  # (n, 3) mean-curvature normal H n
    normals = np.asarray(igl.per_vertex_normals(v, f), dtype=np.float64)
    normals = np.nan_to_num(normals)
    H = np.sign(np.sum(hn * normals, axis=1)) * np.linalg.norm(hn, axis=1)
    boundary = shape.boundary_mask
    if boundary.any() and not boundary.all():
        e = shape.edges
        w = (~boundary[e[:, 1]]).astype(float), (~boundary[e[:, 0]]).astype(float)
        n = shape.n_vertices
        A = sp.coo_matrix(
            (np.concatenate(w), (np.concatenate([e[:, 0], e[:, 1]]), np.concatenate([e[:, 1], e[:, 0]]))), shape=(n, n)
        ).tocsr()
        cnt = np.asarray(A.sum(axis=1)).ravel()
        avg = (A @ np.where(boundary, 0.0, H)) / np.maximum(cnt, 1)
        H = np.where(boundary & (cnt > 0), avg, H)
    return H * shape.sqrt_area if scale_free else H


def curvature(shape: Shape, kind: str = "both", *, scale_free: bool = True) -> np.ndarray:
    """Curvature descriptor: ``(n, 1)`` for ``"gaussian"``/``"mean"``, ``(n, 2)`` ``[K, H]`` for ``"both"``."""
    if kind not in KINDS:
        raise NRPInputError(f"unknown curvature kind '{kind}'. Fix: use one of {', '.join(KINDS)}.")
    cols = []
    if kind in ("gaussian", "both"):
        cols.append(gaussian_curvature(shape, scale_free=scale_free))
    if kind in ("mean", "both"):
        cols.append(mean_curvature(shape, scale_free=scale_free))
    return np.stack(cols, axis=1)


def curvature_descriptor(shape: Shape, kind: str = "both", *, scale_free: bool = True) -> np.ndarray:
    """Alias of :func:`curvature` (the name the combined descriptor looks up first)."""
    return curvature(shape, kind, scale_free=scale_free)

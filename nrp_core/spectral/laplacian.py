"""Laplace-Beltrami stiffness and lumped mass matrices, robust to poor meshes.

Convention: ``S`` is positive semi-definite (``-igl.cotmatrix``), so the generalised
problem ``S phi = lam M phi`` has ``lam >= 0``. Units: ``S`` is unitless, the diagonal
``M`` is in model units squared, eigenvalues ``lam`` in 1 / model units squared.

Methods (``method=`` argument):

- ``"cotan"``: libigl cotangent stiffness + Voronoi (mixed) lumped mass.
- ``"intrinsic_delaunay"``: the cotangent Laplacian of the intrinsic Delaunay
  triangulation (libigl; Fisher et al. 2007) + its intrinsic Voronoi mass. All edge
  weights are non-negative, so the operator is a well-behaved M-matrix even on
  meshes with slivers and many obtuse triangles. Equal to ``"cotan"`` on a mesh
  that is already Delaunay.
- ``"tufted"``: robust_laplacian's tufted-cover intrinsic Delaunay Laplacian
  (Sharp & Crane 2020), for non-manifold meshes.
- ``"point_cloud"``: robust_laplacian's point-cloud Laplacian (30 neighbours).
- ``"auto"`` (default): ``point_cloud`` without faces, ``tufted`` when the mesh is
  non-manifold, ``intrinsic_delaunay`` when more than :data:`NON_DELAUNAY_FRACTION`
  of the edges have negative cotangent weight or a weight is extreme or not finite,
  ``cotan`` otherwise.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from nrp_core.errors import NRPInputError
from nrp_core.mesh.shape import Shape

METHODS = ("auto", "cotan", "intrinsic_delaunay", "tufted", "point_cloud")

#: Above this fraction of edges with a negative cotangent weight, ``auto`` switches to
#: the intrinsic Delaunay Laplacian (well-shaped meshes have well under 1 %).
NON_DELAUNAY_FRACTION = 0.02

#: A cotangent weight above this (a triangle angle below ~0.01 degree) counts as degenerate.
EXTREME_WEIGHT = 1e4


def _cotan(v: np.ndarray, f: np.ndarray) -> tuple[sp.csc_matrix, np.ndarray]:
    import igl

    S = sp.csc_matrix(-igl.cotmatrix(v, f))
    m = np.asarray(igl.massmatrix(v, f, igl.MASSMATRIX_TYPE_VORONOI).diagonal()).ravel()
    return S, m


def _intrinsic_delaunay(v: np.ndarray, f: np.ndarray) -> tuple[sp.csc_matrix, np.ndarray]:
    import igl

    L, l_int, f_int = igl.intrinsic_delaunay_cotmatrix(v, f)
    m = np.asarray(igl.massmatrix_intrinsic(l_int, f_int, igl.MASSMATRIX_TYPE_VORONOI).diagonal()).ravel()
    if m.shape[0] < v.shape[0]:  # the intrinsic faces may not reference the last vertex index
        m = np.concatenate([m, np.zeros(v.shape[0] - m.shape[0])])
    return sp.csc_matrix(-L), m


def _tufted(v: np.ndarray, f: np.ndarray) -> tuple[sp.csc_matrix, np.ndarray]:
    import robust_laplacian

    L, M = robust_laplacian.mesh_laplacian(np.ascontiguousarray(v), np.ascontiguousarray(f), mollify_factor=1e-5)
    return sp.csc_matrix(L), np.asarray(M.diagonal()).ravel()


def _point_cloud(v: np.ndarray) -> tuple[sp.csc_matrix, np.ndarray]:
    import robust_laplacian

    L, M = robust_laplacian.point_cloud_laplacian(np.ascontiguousarray(v), mollify_factor=1e-5, n_neighbors=30)
    return sp.csc_matrix(L), np.asarray(M.diagonal()).ravel()


def _needs_intrinsic(S: sp.csc_matrix, n_edges: int) -> bool:
    """True when the cotangent weights show a poorly shaped triangulation."""
    off = sp.triu(S, k=1).tocoo()
    w = -off.data  # cotangent edge weights (positive on Delaunay edges)
    if not np.all(np.isfinite(w)):
        return True
    if w.size and float(np.abs(w).max()) > EXTREME_WEIGHT:
        return True
    return int((w < -1e-12).sum()) > NON_DELAUNAY_FRACTION * max(n_edges, 1)


def resolve_method(shape: Shape, method: str = "auto") -> str:
    """The concrete method ``"auto"`` stands for on this shape (see module docstring)."""
    if method not in METHODS:
        raise NRPInputError(f"unknown Laplacian method '{method}'. Fix: use one of {', '.join(METHODS)}.")
    if shape.is_point_cloud:
        if method not in ("auto", "point_cloud"):
            shape.require_faces(f"the '{method}' Laplacian")
        return "point_cloud"
    if method != "auto":
        return method
    if not shape.is_manifold:
        return "tufted"
    key = "laplacian_auto_method"
    if key not in shape._memo:
        S, _ = _compute(shape, "cotan")
        shape._memo[key] = "intrinsic_delaunay" if _needs_intrinsic(S, shape.edges.shape[0]) else "cotan"
    return shape._memo[key]


def _compute(shape: Shape, method: str) -> tuple[sp.csc_matrix, np.ndarray]:
    memo = f"laplacian:{method}"
    if memo not in shape._memo:
        v, f = shape.vertices, shape.faces
        if method == "cotan":
            S, m = _cotan(v, f)
        elif method == "intrinsic_delaunay":
            S, m = _intrinsic_delaunay(v, f)
        elif method == "tufted":
            S, m = _tufted(v, f)
        else:
            S, m = _point_cloud(v)
        S = sp.csc_matrix(0.5 * (S + S.T))
        if not (np.all(np.isfinite(S.data)) and np.all(np.isfinite(m)) and np.all(m > 0)):
            if method in ("cotan", "intrinsic_delaunay"):
                S, m = _compute(shape, "tufted")  # degenerate geometry: the most robust operator
            else:
                raise NRPInputError(
                    f"'{shape.name}': the Laplacian has non-finite or zero-area entries even with the robust "
                    f"'{method}' method. Fix: remove isolated or coincident vertices and degenerate faces "
                    "(Blender: Mesh > Clean Up > Merge by Distance / Degenerate Dissolve)."
                )
        shape._memo[memo] = (S, m)
    return shape._memo[memo]


def laplacian(shape: Shape, method: str = "auto") -> tuple[sp.csc_matrix, sp.csc_matrix]:
    """Return ``(S, M)``: ``(n, n)`` float64 PSD stiffness and diagonal lumped mass (csc).

    ``method`` is one of :data:`METHODS`; memoised on ``shape._memo`` per method.
    """
    S, m = _compute(shape, resolve_method(shape, method))
    return S, sp.diags(m).tocsc()


def stiffness_and_mass(shape: Shape, method: str = "auto") -> tuple[sp.csc_matrix, np.ndarray, str]:
    """``(S (n, n) csc, mass (n,) float64, resolved method)``: the mass as a vector."""
    resolved = resolve_method(shape, method)
    S, m = _compute(shape, resolved)
    return S, m, resolved

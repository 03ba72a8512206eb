"""Cotangent stiffness and lumped mass matrices (libigl).

Convention: ``stiffness`` is positive semi-definite (``-igl.cotmatrix``), so the
generalised problem ``S phi = lam M phi`` has ``lam >= 0``. Units: S is unitless,
M is in model units squared.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from nrp_core.mesh.shape import Shape


def laplacian(shape: Shape) -> tuple[sp.csc_matrix, sp.csc_matrix]:
    """Return ``(S, M)``: ``(n, n)`` float64 PSD cotangent stiffness, diagonal lumped mass."""
    shape.require_faces("the Laplace-Beltrami operator")
    if "laplacian" not in shape._memo:
        import igl

        v, f = shape.vertices, shape.faces
        S = -igl.cotmatrix(v, f)
        M = igl.massmatrix(v, f, igl.MASSMATRIX_TYPE_VORONOI)
        shape._memo["laplacian"] = (sp.csc_matrix(S), sp.csc_matrix(M))
    return shape._memo["laplacian"]

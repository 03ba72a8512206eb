"""Batched heat-method geodesic distance rows, for evaluation.

:func:`geodesic_rows` returns the distances from many sources at once (one row per source),
which :mod:`nrp_core.geodesics` (nearest-of-sources distances) does not offer. Both heat
solves are pre-factorised once and applied to blocks of right-hand sides, so a 5k-vertex
shape with 3.5k sources takes about a second instead of 3.5k separate solves.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from nrp_core.mesh.shape import Shape


class GeodesicRows:
    """Pre-factorised heat method on ``shape``; distances in model units (float64)."""

    def __init__(self, shape: Shape, t_factor: float = 1.0):
        import igl

        shape.require_faces("geodesic evaluation")
        v, f = shape.vertices, shape.faces
        self.n = v.shape[0]
        L = sp.csc_matrix(-igl.cotmatrix(v, f))
        M = sp.csc_matrix(igl.massmatrix(v, f, igl.MASSMATRIX_TYPE_VORONOI))
        e = shape.edges
        h2 = float(np.mean(np.sum((v[e[:, 0]] - v[e[:, 1]]) ** 2, axis=1)))
        t = t_factor * h2
        self._heat = sla.splu(sp.csc_matrix(M + t * L))
        self._poisson = sla.splu(sp.csc_matrix(L + 1e-8 * M.diagonal().mean() * sp.identity(self.n)))
        G = sp.csr_matrix(igl.grad(v, f))  # (3m, n)
        m = f.shape[0]
        self._G = G
        self._m = m
        fa = shape.face_areas
        # divergence of a per-face vector field X (3m,): D = -G^T diag(area) (integrated)
        self._D = sp.csr_matrix(G.T @ sp.diags(np.tile(fa, 3)))

    def rows(self, sources: np.ndarray, block: int = 512) -> np.ndarray:
        """``(s, n) float32`` geodesic distance from each of ``sources (s,)`` to every vertex."""
        sources = np.asarray(sources, dtype=np.int64).reshape(-1)
        out = np.empty((sources.size, self.n), dtype=np.float32)
        m = self._m
        for b0 in range(0, sources.size, block):
            src = sources[b0 : b0 + block]
            rhs = np.zeros((self.n, src.size))
            rhs[src, np.arange(src.size)] = 1.0
            u = self._heat.solve(rhs)
            g = (self._G @ u).reshape(3, m, -1)
            norm = np.sqrt((g**2).sum(0))
            X = -g / np.maximum(norm, 1e-300)[None]
            div = self._D @ X.reshape(3 * m, -1)
            phi = self._poisson.solve(div)
            phi = phi - phi[src, np.arange(src.size)][None, :]
            out[b0 : b0 + block] = np.maximum(phi, 0.0).T
        return out

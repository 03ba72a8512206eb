"""The k smallest generalised eigenpairs of the Laplace-Beltrami operator."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse.linalg as sla

from nrp_core.mesh.shape import Shape
from nrp_core.spectral.laplacian import laplacian


@dataclass(frozen=True)
class Eigenbasis:
    """``evals`` (k,) float64 ascending, ``evecs`` (n, k) float64 M-orthonormal, ``mass`` (n,) float64."""

    evals: np.ndarray
    evecs: np.ndarray
    mass: np.ndarray

    @property
    def k(self) -> int:
        return int(self.evals.shape[0])


def eigenbasis(shape: Shape, k: int = 100) -> Eigenbasis:
    """Return the ``k`` smallest eigenpairs of ``S phi = lam M phi`` (memoised on the shape)."""
    key = f"eigenbasis:{k}"
    if key not in shape._memo:
        S, M = laplacian(shape)
        k_eff = min(k, shape.n_vertices - 2)
        evals, evecs = sla.eigsh(S, k=k_eff, M=M, sigma=-0.01)
        order = np.argsort(evals)
        shape._memo[key] = Eigenbasis(np.maximum(evals[order], 0.0), evecs[:, order], np.asarray(M.diagonal()))
    return shape._memo[key]

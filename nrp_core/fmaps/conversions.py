"""Conversions between pointwise and functional maps.

Convention (used across :mod:`nrp_core.fmaps`): a pointwise map ``T`` goes from SOURCE
vertices to TARGET vertices, ``T[i]`` = target vertex of source vertex ``i`` (int64,
(n1,)). Its functional map is the pull-back ``C = Phi1^+ Pi Phi2`` of shape ``(k1, k2)``:
it carries a target function (coefficients in the target basis, (k2,)) to the source
(coefficients in the source basis, (k1,)). ``Phi1 (n1, >=k1)``, ``Phi2 (n2, >=k2)`` are
mass-orthonormal eigenbases; ``mass1 (n1,)`` the lumped source mass.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def p2p_to_fm(T: np.ndarray, phi1: np.ndarray, phi2: np.ndarray, mass1: np.ndarray | None = None) -> np.ndarray:
    """``(k1, k2) float64`` pull-back of the pointwise map ``T`` (n1,) restricted to the bases.

    With ``mass1`` the projection uses the M-orthonormality (``Phi1^T M1``); without it
    (sub-sampled points) it is a least-squares fit.
    """
    target_vals = phi2[np.asarray(T, dtype=np.int64)]
    if mass1 is not None:
        return phi1.T @ (mass1[:, None] * target_vals)
    return np.linalg.lstsq(phi1, target_vals, rcond=None)[0]


def fm_to_p2p(C: np.ndarray, phi1: np.ndarray, phi2: np.ndarray, *, return_dist: bool = False, tree: cKDTree | None = None):
    """Pointwise map ``(n1,) int64`` from a functional map ``C (k1, k2)``.

    Each source vertex ``i`` goes to the target vertex whose spectral embedding
    ``Phi2[j, :k2]`` is nearest to ``Phi1[i, :k1] @ C`` (kd-tree nearest neighbour).
    """
    k1, k2 = C.shape
    query = phi1[:, :k1] @ C
    if tree is None:
        tree = cKDTree(phi2[:, :k2])
    dist, idx = tree.query(query, k=1, workers=-1)
    idx = idx.astype(np.int64)
    return (idx, dist) if return_dist else idx

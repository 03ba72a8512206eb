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

from nrp_core.progress import tick

BLOCK_BYTES = 16 * 2**20  # one block of query-to-data squared distances: 16 MiB


def distance_block_rows(n_data: int, itemsize: int, budget: int = BLOCK_BYTES) -> int:
    """Query rows per block so that one ``(rows, n_data)`` distance block fits ``budget`` bytes.

    A power of two in [64, 2048]. A block small enough to stay in cache keeps the argmin pass
    over it from re-reading memory; hence the modest default budget.
    """
    rows = budget // max(1, n_data * itemsize)
    return int(min(2048, max(64, 2 ** int(np.floor(np.log2(max(rows, 1)))))))


def nearest_rows(
    query: np.ndarray, data: np.ndarray, block: int | None = None, dtype=np.float64
) -> tuple[np.ndarray, np.ndarray]:
    """Exact Euclidean nearest row of ``data (N, d)`` for every row of ``query (Q, d)``.

    Brute force with BLAS (``|q|^2 - 2 q.x + |x|^2``) in blocks of ``block`` query rows
    (default: :func:`distance_block_rows`), rather than a kd-tree, which gains nothing in the d = 30..200
    dimensional spectral embeddings used here. Returns ``(index (Q,) int64, distance (Q,) float64)``.
    ``dtype=np.float32`` halves the memory traffic; near-ties (relative distance gaps below ~1e-6) may
    then resolve differently, which is harmless where the map is only scored.
    """
    if dtype != np.float64:
        query, data = np.asarray(query, dtype=dtype), np.asarray(data, dtype=dtype)
    if block is None:
        block = distance_block_rows(data.shape[0], np.dtype(dtype).itemsize)
    dn = np.einsum("ij,ij->i", data, data)
    # -2 x^T once (scaling by a power of two is exact, so q @ (-2 x^T) == -2 (q @ x^T) bit for bit);
    # one product and one in-place add per block instead of three full-size temporaries.
    minus_two_dataT = np.ascontiguousarray((data * data.dtype.type(-2.0)).T)
    idx = np.empty(query.shape[0], dtype=np.int64)
    dist = np.empty(query.shape[0], dtype=np.float64)
    for b0 in range(0, query.shape[0], block):
        q = query[b0 : b0 + block]
        d2 = q @ minus_two_dataT
        d2 += dn
        j = np.argmin(d2, axis=1)
        idx[b0 : b0 + block] = j
        dist[b0 : b0 + block] = np.sqrt(np.maximum(d2[np.arange(q.shape[0]), j] + np.einsum("ij,ij->i", q, q), 0.0))
        tick()
    return idx, dist


def p2p_to_fm(T: np.ndarray, phi1: np.ndarray, phi2: np.ndarray, mass1: np.ndarray | None = None) -> np.ndarray:
    """``(k1, k2) float64`` pull-back of the pointwise map ``T`` (n1,) restricted to the bases.

    With ``mass1`` the projection uses the M-orthonormality (``Phi1^T M1``); without it
    (sub-sampled points) it is a least-squares fit.
    """
    target_vals = phi2[np.asarray(T, dtype=np.int64)]
    if mass1 is not None:
        return phi1.T @ (mass1[:, None] * target_vals)
    return np.linalg.lstsq(phi1, target_vals, rcond=None)[0]


def fm_to_p2p(
    C: np.ndarray,
    phi1: np.ndarray,
    phi2: np.ndarray,
    *,
    return_dist: bool = False,
    adjoint: bool = True,
    dtype=np.float64,
):
    """Pointwise map ``(n1,) int64`` from a functional map ``C (k1, k2)``.

    ``adjoint=True`` (default, as ZoomOut/pyFM): source vertex ``i`` goes to the target vertex
    ``j`` minimising ``||Phi1[i, :k1] - Phi2[j, :k2] C^T||``; ``adjoint=False``: minimising
    ``||Phi1[i] C - Phi2[j]||``. Equal for orthogonal ``C``. ``dtype``: the precision of the
    nearest-neighbour search (:func:`nearest_rows`).
    """
    k1, k2 = C.shape
    if adjoint:
        idx, dist = nearest_rows(phi1[:, :k1], phi2[:, :k2] @ C.T, dtype=dtype)
    else:
        idx, dist = nearest_rows(phi1[:, :k1] @ C, phi2[:, :k2], dtype=dtype)
    return (idx, dist) if return_dist else idx

"""ZoomOut (Melzi et al. 2019): spectral upsampling of a functional map, sub-sampled.

Alternates ``T = fm_to_p2p(C_k)`` and ``C_{k+step} = p2p_to_fm(T)`` while the basis grows.
On large meshes the iterations run on farthest-point samples of both shapes (the map is
sample -> sample, ``C`` fitted by least squares) and only the final conversion runs at full
resolution. Conventions as in :mod:`nrp_core.fmaps.conversions`.
"""

from __future__ import annotations

import numpy as np

from nrp_core.fmaps.conversions import fm_to_p2p, p2p_to_fm
from nrp_core.progress import tick


def solve_upper(R: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``X`` with ``R X = rhs`` for the leading block ``R (k, k)`` of a QR factor, in the least-squares
    sense when ``R`` is (numerically) singular.

    ``R`` is singular when the sampled basis functions are linearly dependent, e.g. a mesh with
    several components whose constant functions vanish on every sample (no sample on a small
    piece). The minimum-norm solution then fits the samples as well as any, instead of failing.
    """
    d = np.abs(np.diag(R))
    if d.size and d.min() > 1e-10 * max(d.max(), 1e-300):
        return np.linalg.solve(R, rhs)
    return np.linalg.lstsq(R, rhs, rcond=1e-10)[0]


def zoomout(
    C0: np.ndarray,
    phi1: np.ndarray,
    phi2: np.ndarray,
    mass1: np.ndarray,
    *,
    k_final: int | None = None,
    step: int = 1,
    samples1: np.ndarray | None = None,
    samples2: np.ndarray | None = None,
    return_p2p: bool = True,
    dtype=np.float64,
):
    """Refine ``C0 (k0, k0')`` to ``(k_final, k_final)``; return ``(C, T)`` with ``T (n1,) int64`` full-res.

    ``samples1``/``samples2``: optional sample indices on source/target (int64); when given
    the iterations use them (``T`` maps samples1 -> positions in samples2). ``dtype``: the
    precision of the nearest-neighbour searches (:func:`nrp_core.fmaps.conversions.nearest_rows`).
    """
    kmax = min(phi1.shape[1], phi2.shape[1]) if k_final is None else min(k_final, phi1.shape[1], phi2.shape[1])
    C = C0
    sub = samples1 is not None
    p1 = phi1[samples1] if sub else phi1
    p2 = phi2[samples2] if sub else phi2
    if sub:  # least squares on samples for every leading-k block from one QR: P1[:, :k] = Q[:, :k] R[:k, :k]
        Q, R = np.linalg.qr(p1[:, :kmax])
    k = C0.shape[0]
    while True:
        T = fm_to_p2p(C, p1, p2, dtype=dtype)
        tick(detail=f"ZoomOut {k}/{kmax}")
        if k >= kmax:
            break
        k = min(k + step, kmax)
        if sub:
            C = solve_upper(R[:k, :k], Q[:, :k].T @ p2[T, :k])
        else:
            C = p2p_to_fm(T, p1[:, :k], p2[:, :k], mass1)
    if not return_p2p:
        return C
    T_full = fm_to_p2p(C, phi1, phi2) if sub else T
    return C, T_full


def zoomout_bijective(
    C12: np.ndarray,
    C21: np.ndarray,
    phi1: np.ndarray,
    phi2: np.ndarray,
    *,
    k_final: int | None = None,
    step: int = 1,
    samples1: np.ndarray | None = None,
    samples2: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Two-way ("bijective") ZoomOut: refine both directions with a consistency term.

    ``C12 (k, k)`` is the pull-back of the map source -> target (``Phi2[T12] ~ Phi1 C12``),
    ``C21 (k, k)`` that of target -> source (``Phi1[T21] ~ Phi2 C21``); ``phi1 (n1, K)``,
    ``phi2 (n2, K)`` the bases, optionally restricted to ``samples1``/``samples2`` (int64).
    Each pointwise step picks ``T12[i] = argmin_j ||Phi1[i] - Phi2[j] C12^T||^2 +
    ||Phi1[i] - Phi2[j] C21||^2`` (adjoint ZoomOut term + ``T21 o T12 = id``), i.e. the
    nearest neighbour of ``Phi1[i]`` among the rows of ``Phi2 (C12^T + C21) / 2``, and
    symmetrically for ``T21``; then both ``C`` grow by ``step`` (least squares on the
    samples). Returns ``(C12, C21)`` of size ``(k_final, k_final)``.
    """
    kmax = min(phi1.shape[1], phi2.shape[1]) if k_final is None else min(k_final, phi1.shape[1], phi2.shape[1])
    p1 = phi1 if samples1 is None else phi1[samples1]
    p2 = phi2 if samples2 is None else phi2[samples2]
    Q1, R1 = np.linalg.qr(p1[:, :kmax])
    Q2, R2 = np.linalg.qr(p2[:, :kmax])
    k = C12.shape[0]
    if C21.shape != (k, k) or C12.shape != (k, k):
        raise ValueError(f"C12 {C12.shape} and C21 {C21.shape} must be square and of one size")
    while True:
        T12 = fm_to_p2p(0.5 * (C12 + C21.T), p1, p2)
        T21 = fm_to_p2p(0.5 * (C21 + C12.T), p2, p1)
        tick(detail=f"two-way ZoomOut {k}/{kmax}")
        if k >= kmax:
            return C12, C21
        k = min(k + step, kmax)
        C12 = solve_upper(R1[:k, :k], Q1[:, :k].T @ p2[T12, :k])
        C21 = solve_upper(R2[:k, :k], Q2[:, :k].T @ p1[T21, :k])

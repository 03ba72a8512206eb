"""Re-oriented candidates: keep a candidate's landmarks, force the orientation.

On human bodies the low-frequency spectrum has, besides the left/right mirror, a second
near-symmetry: the front/back reflection that keeps left and right. Spectral and SHOT initial
maps then can end in the *reflected* map (orientation reversed), whose left/right mirror is a
half-turn about the body axis: orientation-preserving, nearly isometric at coarse scale, and
wrong everywhere. The right map can lie in the basin of none of the initial maps.

The reflected map still sends the extremities (hands, feet, head: the first farthest-point
samples) to the right places, because a reflection of a thin limb barely moves its tip. A
new functional map that preserves heat kernels around those landmark pairs together with the
descriptors, under the orientation-PRESERVING term, lands in the right map's basin, from
which ZoomOut refines it.
"""

from __future__ import annotations

import numpy as np

from nrp_core.fmaps.energies import add_descriptor_terms, normal_equations, solve_normal_equations


def landmark_heat_coefficients(
    evals: np.ndarray, evecs: np.ndarray, landmarks: np.ndarray, times: tuple[float, ...]
) -> np.ndarray:
    """Basis coefficients ``(k, len(landmarks) * len(times)) float64`` of heat kernels at landmarks.

    ``evals (k,)``, ``evecs (n, k)``: unit-area eigenpairs, M-orthonormal; ``landmarks``:
    int64 vertex indices; ``times``: diffusion times in unit-area units. The heat kernel
    ``h_t(x, l) = sum_i exp(-lambda_i t) phi_i(x) phi_i(l)`` has coefficients
    ``exp(-lambda_i t) phi_i(l)``.
    """
    P = evecs[np.asarray(landmarks, dtype=np.int64)]  # (m, k)
    return np.concatenate([np.exp(-evals * t)[:, None] * P.T for t in times], axis=1)


def reoriented_map(
    A: np.ndarray,
    B: np.ndarray,
    sp1,
    sp2,
    landmarks1: np.ndarray,
    landmarks2: np.ndarray,
    orient: list,
    *,
    times: tuple[float, ...] = (0.005, 0.02),
    w_orient: float = 1.0,
    w_lap: float = 1e-2,
    base: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Orientation-preserving functional map ``C (k, k)`` that keeps the landmark pairs.

    ``A (k, q)``, ``B (k, q)``: normalised descriptor coefficients of source and target on
    ``k`` basis functions; ``sp1``, ``sp2``: :class:`nrp_core.fmaps.spectral_shape.SpectralShape`;
    ``landmarks1``, ``landmarks2``: int64 vertex pairs (source, its image); ``orient``: the
    normalised orientation operator pairs on the same ``k`` functions; ``base``: the normal
    equations of the same energy without landmarks (:func:`base_equations`), to reuse
    across calls.
    """
    k = A.shape[0]
    Al = landmark_heat_coefficients(sp1.evals[:k], sp1.evecs[:, :k], landmarks1, times)
    Bl = landmark_heat_coefficients(sp2.evals[:k], sp2.evecs[:, :k], landmarks2, times)
    nrm = np.linalg.norm(Al, axis=0) + np.linalg.norm(Bl, axis=0) + 1e-300
    H, g = base if base is not None else base_equations(A, B, sp1, sp2, orient, w_orient=w_orient, w_lap=w_lap)
    H, g = add_descriptor_terms(H, g, Al / nrm, Bl / nrm)
    return solve_normal_equations(H, g, k, B.shape[0])


def base_equations(
    A: np.ndarray, B: np.ndarray, sp1, sp2, orient: list, *, w_orient: float = 1.0, w_lap: float = 1e-2
) -> tuple[np.ndarray, np.ndarray]:
    """Normal equations of :func:`reoriented_map`'s energy before the landmark terms."""
    k = A.shape[0]
    return normal_equations(
        A, B, sp1.evals[:k], sp2.evals[:k], w_lap=w_lap, orient=orient, w_orient=w_orient, orient_sign=1.0
    )

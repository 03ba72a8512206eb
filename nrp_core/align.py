"""Best rigid or similarity alignment of matched point sets (weighted Kabsch / Umeyama)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nrp_core.errors import NRPInputError

ALIGN_MODES = ("none", "rigid", "similarity")


@dataclass(frozen=True)
class Alignment:
    """``x -> scale * rotation @ x + translation``; ``rotation`` (3, 3), ``translation`` (3,)."""

    rotation: np.ndarray
    translation: np.ndarray
    scale: float = 1.0
    mode: str = "none"

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Transform ``(n, 3)`` points."""
        return self.scale * points @ self.rotation.T + self.translation

    def matrix(self) -> np.ndarray:
        """The ``(4, 4)`` homogeneous matrix."""
        m = np.eye(4)
        m[:3, :3] = self.scale * self.rotation
        m[:3, 3] = self.translation
        return m


def identity() -> Alignment:
    return Alignment(np.eye(3), np.zeros(3), 1.0, "none")


def fit_alignment(
    src: np.ndarray, dst: np.ndarray, mode: str = "rigid", weights: np.ndarray | None = None
) -> Alignment:
    """Least-squares ``Alignment`` taking ``src`` (n, 3) onto ``dst`` (n, 3).

    ``mode``: ``none`` (identity), ``rigid`` (rotation + translation, no reflection) or
    ``similarity`` (plus one uniform scale). ``weights`` (n,) >= 0, default uniform.
    """
    if mode not in ALIGN_MODES:
        raise NRPInputError(f"unknown alignment '{mode}'. Fix: use one of {', '.join(ALIGN_MODES)}.")
    if mode == "none":
        return identity()
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    w = np.ones(len(src)) if weights is None else np.asarray(weights, dtype=np.float64)
    if len(src) < 3 or w.sum() <= 0:
        raise NRPInputError(
            "fewer than 3 matched points to align. Fix: the map matches almost nothing; use --align none or a better map."
        )
    w = w / w.sum()
    mu_s = w @ src
    mu_d = w @ dst
    xs = src - mu_s
    xd = dst - mu_d
    cov = (xd * w[:, None]).T @ xs
    u, sig, vt = np.linalg.svd(cov)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    corr = np.diag([1.0, 1.0, d])
    rot = u @ corr @ vt
    scale = 1.0
    if mode == "similarity":
        var_s = float(w @ np.sum(xs**2, axis=1))
        scale = float(np.sum(sig * np.diag(corr)) / var_s) if var_s > 0 else 1.0
    trans = mu_d - scale * rot @ mu_s
    return Alignment(rot, trans, scale, mode)


def robust_alignment(
    src: np.ndarray,
    dst: np.ndarray,
    mode: str = "rigid",
    weights: np.ndarray | None = None,
    iterations: int = 4,
    cutoff: float = 2.5,
) -> Alignment:
    """:func:`fit_alignment` re-fitted without points whose residual exceeds ``cutoff`` x median.

    Local deformations (a bump, a moved tooth) then do not tilt the alignment of the rest.
    """
    w = np.ones(len(src)) if weights is None else np.asarray(weights, dtype=np.float64).copy()
    al = fit_alignment(src, dst, mode, w)
    if mode == "none":
        return al
    for _ in range(iterations):
        r = np.linalg.norm(al.apply(src) - dst, axis=1)
        med = np.median(r[w > 0]) if np.any(w > 0) else 0.0
        keep = r <= cutoff * max(med, 1e-12)
        w_new = np.where(keep, w if weights is None else np.asarray(weights, dtype=np.float64), 0.0)
        if w_new.sum() <= 0 or np.array_equal(w_new > 0, w > 0):
            break
        w = w_new
        al = fit_alignment(src, dst, mode, w)
    return al

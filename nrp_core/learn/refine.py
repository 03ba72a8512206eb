"""Optional refinement of a learned map by ZoomOut (Melzi et al. 2019) onto the reference.

The learned point map ``T`` (shape -> reference) is turned into a small functional map
``C0`` (``k0 x k0``, least squares on the vertices whose top probability is at least
the median, so uncertain vertices do not steer it) and upsampled to ``k_final`` by
:func:`nrp_core.fmaps.zoomout.zoomout` on farthest-point samples. Meant for complete
shapes (ZoomOut assumes both surfaces are whole); bases are the unit-area eigenbases of
:func:`nrp_core.learn.features.shape_features`.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from nrp_core.fmaps.conversions import nearest_rows
from nrp_core.fmaps.slanted import estimate_rank
from nrp_core.fmaps.zoomout import zoomout
from nrp_core.geodesics.fps import farthest_point_samples


def zoomout_refine(
    T: np.ndarray,
    confidence: np.ndarray,
    feats_src: dict,
    feats_ref: dict,
    pts_src: np.ndarray,
    pts_ref: np.ndarray,
    *,
    k0: int = 20,
    k_final: int = 80,
    n_samples: int = 1500,
    seed: int = 0,
) -> np.ndarray:
    """Refined map ``(n_src,) int64`` (internal indices both sides) from ``T (n_src,)`` and its ``confidence (n_src,)``.

    ``pts_src``/``pts_ref``: ``(n, 3)`` vertex positions, for the farthest-point samples.
    """
    phi1 = np.asarray(feats_src["evecs"], dtype=np.float64)
    phi2 = np.asarray(feats_ref["evecs"], dtype=np.float64)
    k_final = int(min(k_final, phi1.shape[1], phi2.shape[1]))
    k0 = int(min(k0, k_final))
    sel = np.flatnonzero(confidence >= np.median(confidence))
    C0 = np.linalg.lstsq(phi1[sel, :k0], phi2[T[sel], :k0], rcond=None)[0]  # (k0, k0): phi1 C0 ~ phi2[T]
    s1 = farthest_point_samples(np.asarray(pts_src, dtype=np.float64), min(n_samples, phi1.shape[0]), seed)
    s2 = farthest_point_samples(np.asarray(pts_ref, dtype=np.float64), min(n_samples, phi2.shape[0]), seed)
    _, T_full = zoomout(
        C0, phi1, phi2, np.asarray(feats_src["mass"], dtype=np.float64), k_final=k_final, samples1=s1, samples2=s2
    )
    return np.asarray(T_full, dtype=np.int64)


def partial_zoomout_refine(
    T: np.ndarray,
    confidence: np.ndarray,
    feats_part: dict,
    feats_ref: dict,
    area_part: float,
    area_ref: float,
    pts_part: np.ndarray,
    pts_ref: np.ndarray,
    *,
    k0: int = 20,
    k_final: int = 60,
    n_samples: int = 1500,
    region_radius: float = 0.05,
    step: int = 2,
    n_outer: int = 1,
    seed: int = 0,
) -> np.ndarray:
    """Refined map ``(n_part,) int64`` (internal indices) of an incomplete scan into the complete reference.

    Rectangular ZoomOut (the part-to-whole functional map is slanted, Rodola et al. 2017):
    both spectra are put on the reference's scale (the part's unit-area basis of area
    ``area_part`` rescaled by ``area_part / area_ref``), the part's rank
    ``r = #{lam_part < lam_ref[k_final - 1]}`` (:func:`nrp_core.fmaps.partial.estimate_rank`)
    sets how many part eigenfunctions go with ``kw`` reference ones (``kp = kw r / k_final``),
    and the reference side is restricted to the predicted region: reference vertices within
    ``region_radius * sqrt(area_ref)`` (Euclidean) of a confident network target (top
    probability at least the median). ``C (kp, kw)`` is fitted on the confident vertices
    first, then grown by ``step`` on farthest-point samples; the final map is the nearest
    region vertex in the spectral embedding. ``n_outer > 1`` repeats it with the region and the
    first fit taken from the refined map (all vertices). ``T``, ``confidence``: the network's map
    ``(n_part,)`` in reference internal indices; ``pts_*``: ``(n, 3)`` positions.
    """
    ratio = float(area_part) / float(area_ref)
    phi_p = np.asarray(feats_part["evecs"], dtype=np.float64) / np.sqrt(ratio)
    ev_p = np.asarray(feats_part["evals"], dtype=np.float64) / ratio
    phi_r = np.asarray(feats_ref["evecs"], dtype=np.float64)
    ev_r = np.asarray(feats_ref["evals"], dtype=np.float64)
    k_final = int(min(k_final, phi_r.shape[1]))
    r = int(min(estimate_rank(ev_p, ev_r[:k_final]), phi_p.shape[1]))
    kp_of = lambda kw: int(min(max(round(kw * r / k_final), 3), phi_p.shape[1]))  # noqa: E731
    conf = np.asarray(confidence, dtype=np.float64)
    sure = np.flatnonzero(conf >= np.median(conf))
    pts_ref = np.asarray(pts_ref, dtype=np.float64)
    sp_ = farthest_point_samples(np.asarray(pts_part, dtype=np.float64), min(n_samples, phi_p.shape[0]), seed)
    T = np.asarray(T, dtype=np.int64)
    for _ in range(max(int(n_outer), 1)):
        near = cKDTree(pts_ref[np.unique(T[sure])]).query(
            pts_ref, distance_upper_bound=region_radius * np.sqrt(area_ref)
        )[0]
        region = np.flatnonzero(np.isfinite(near))
        kw = int(min(k0, k_final))
        kp = kp_of(kw)
        C = np.linalg.lstsq(phi_r[T[sure], :kw], phi_p[sure, :kp], rcond=None)[0].T  # phi_r[T] C^T ~ phi_p
        sr = region[farthest_point_samples(pts_ref[region], min(n_samples, region.size), seed)]
        while True:
            Ts, _ = nearest_rows(phi_p[sp_, :kp], phi_r[sr, :kw] @ C.T)
            if kw >= k_final:
                break
            kw = min(kw + step, k_final)
            kp = kp_of(kw)
            C = np.linalg.lstsq(phi_r[sr[Ts], :kw], phi_p[sp_, :kp], rcond=None)[0].T
        Tl, _ = nearest_rows(phi_p[:, :kp], phi_r[region, :kw] @ C.T)
        T = np.asarray(region[Tl], dtype=np.int64)
        sure = np.arange(T.size)  # later rounds: the region and the first fit from the refined map
    return T

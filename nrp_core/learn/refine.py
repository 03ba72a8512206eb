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

from nrp_core.fmaps.zoomout import farthest_point_samples, zoomout


def zoomout_refine(T: np.ndarray, confidence: np.ndarray, feats_src: dict, feats_ref: dict, pts_src: np.ndarray,
                   pts_ref: np.ndarray, *, k0: int = 20, k_final: int = 80, n_samples: int = 1500, seed: int = 0) -> np.ndarray:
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
    _, T_full = zoomout(C0, phi1, phi2, np.asarray(feats_src["mass"], dtype=np.float64), k_final=k_final,
                        samples1=s1, samples2=s2)
    return np.asarray(T_full, dtype=np.int64)

"""Correspondence accuracy: geodesic error, Princeton curve, overlap IoU/precision/recall.

Conventions: ``pred`` and ``gt`` are ``(n_source,) int64`` target vertex per source vertex,
-1 = no counterpart (in the SAME vertex indexing as the target mesh passed in). Errors are
geodesic distances on the target between ``pred[i]`` and ``gt[i]``, divided by
``sqrt(target area)`` (default) or the target's geodesic diameter (``normalize="diameter"``);
"x100" numbers in reports are these means times 100.
"""

from __future__ import annotations

import numpy as np

from nrp_core.errors import NRPInputError
from nrp_core.evaluate.geodesic_rows import GeodesicRows
from nrp_core.mesh.shape import Shape

PRINCETON_MAX = 0.25


def _internal(target: Shape, idx: np.ndarray) -> np.ndarray:
    return target.original_to_internal_indices(idx)


def pointwise_geodesic_error(
    pred: np.ndarray,
    gt: np.ndarray,
    target: Shape,
    *,
    rows: GeodesicRows | None = None,
    normalize: str = "sqrt_area",
    dist_rows: tuple[np.ndarray, np.ndarray] | None = None,
):
    """Per-point normalised error ``(n_eval,) float64`` and the evaluated source indices ``(n_eval,)``.

    Evaluated points: ``gt >= 0`` and ``pred >= 0``. ``dist_rows``: optional precomputed
    ``(sources (s,), D (s, n_target))`` in internal target indices.
    """
    pred = np.asarray(pred, dtype=np.int64).reshape(-1)
    gt = np.asarray(gt, dtype=np.int64).reshape(-1)
    if pred.shape != gt.shape:
        raise NRPInputError(
            f"the map has {pred.size} entries but the ground truth {gt.size}. "
            "Fix: evaluate a map of the same source mesh the ground truth belongs to."
        )
    n_t = target.n_original
    if pred.max(initial=-1) >= n_t or gt.max(initial=-1) >= n_t:
        raise NRPInputError(
            f"map or ground truth points past the target's {n_t} vertices. Fix: pass the right TARGET mesh."
        )
    pi, gi = _internal(target, pred), _internal(target, gt)
    ev = np.flatnonzero((gt >= 0) & (pred >= 0) & (pi >= 0) & (gi >= 0))
    if dist_rows is None:
        rows = rows or GeodesicRows(target)
        src = np.unique(gi[ev])
        D = rows.rows(src)
    else:
        src, D = dist_rows
    pos = np.searchsorted(src, gi[ev])
    err = D[pos, pi[ev]].astype(np.float64)
    if normalize == "sqrt_area":
        err /= target.sqrt_area
    elif normalize == "diameter":
        err /= geodesic_diameter(target, rows)
    else:
        raise NRPInputError(f"unknown normalisation '{normalize}'. Fix: use 'sqrt_area' or 'diameter'.")
    return err, ev


def geodesic_diameter(target: Shape, rows: GeodesicRows | None = None) -> float:
    """Approximate geodesic diameter: double sweep (farthest from farthest of a vertex)."""
    rows = rows or GeodesicRows(target)
    d0 = rows.rows(np.array([0]))[0]
    a = int(np.argmax(d0))
    return float(rows.rows(np.array([a]))[0].max())


def princeton_curve(errors: np.ndarray, r_max: float = PRINCETON_MAX, n: int = 101):
    """``(radii (n,), fraction (n,), area)``: fraction of errors <= r on [0, r_max] and the
    normalised area under that curve in [0, 1] (trapezoid, divided by r_max)."""
    radii = np.linspace(0.0, r_max, n)
    e = np.sort(np.asarray(errors, dtype=np.float64))
    frac = np.searchsorted(e, radii, side="right") / max(e.size, 1) if e.size else np.zeros(n)
    trap = getattr(np, "trapezoid", None) or np.trapz
    area = float(trap(frac, radii) / r_max)
    return radii, frac, area


def overlap_scores(pred_mask: np.ndarray, true_mask: np.ndarray) -> dict[str, float]:
    """IoU, precision, recall of a predicted boolean region against the true one (same length)."""
    p = np.asarray(pred_mask, dtype=bool)
    t = np.asarray(true_mask, dtype=bool)
    inter = float(np.sum(p & t))
    union = float(np.sum(p | t))
    return {
        "iou": inter / union if union else 1.0,
        "precision": inter / float(p.sum()) if p.any() else (1.0 if not t.any() else 0.0),
        "recall": inter / float(t.sum()) if t.any() else 1.0,
    }


def evaluate_map(
    pred: np.ndarray,
    gt: np.ndarray,
    target: Shape,
    *,
    gt_sym: np.ndarray | None = None,
    normalize: str = "sqrt_area",
    pred_target_region: np.ndarray | None = None,
    rows: GeodesicRows | None = None,
    partial: bool | None = None,
) -> dict:
    """All metrics of one map as a JSON-ready dict (errors x1, i.e. fractions of the normaliser).

    Keys: ``mean_error``, ``median_error``, ``n_evaluated``, ``princeton_auc``, ``princeton``
    (radii, fraction); for partial maps (``partial=True``, or by default when ``pred`` has -1
    entries; sparse ground truth alone, as BCICP's 70%, does not make a map partial) also
    ``overlap`` (source side IoU/precision/recall of ``pred >= 0`` vs ``gt >= 0``) and, given
    ``pred_target_region``, ``target_overlap`` against the gt image; with ``gt_sym``
    ``mean_error_symmetric`` (per point the smaller of the two errors) and ``flip_fraction``.
    """
    rows = rows or GeodesicRows(target)
    pred = np.asarray(pred, dtype=np.int64)
    gt = np.asarray(gt, dtype=np.int64)
    gi = _internal(target, gt)
    srcs = [gi[gi >= 0]]
    if gt_sym is not None:
        gt_sym = np.asarray(gt_sym, dtype=np.int64)
        gsi = _internal(target, gt_sym)
        srcs.append(gsi[gsi >= 0])
    src = np.unique(np.concatenate(srcs))
    D = rows.rows(src)
    err, ev = pointwise_geodesic_error(pred, gt, target, rows=rows, normalize=normalize, dist_rows=(src, D))
    radii, frac, auc = princeton_curve(err)
    out = {
        "normalize": normalize,
        "mean_error": float(err.mean()) if err.size else float("nan"),
        "median_error": float(np.median(err)) if err.size else float("nan"),
        "max_error": float(err.max()) if err.size else float("nan"),
        "n_evaluated": int(err.size),
        "n_gt": int((gt >= 0).sum()),
        "princeton_auc": auc,
        "princeton": {"radii": radii.tolist(), "fraction": frac.tolist()},
    }
    if partial if partial is not None else bool((pred < 0).any()):
        out["overlap"] = overlap_scores(pred >= 0, gt >= 0)
        if pred_target_region is not None:
            true_img = np.zeros(target.n_original, dtype=bool)
            true_img[gt[gt >= 0]] = True
            out["target_overlap"] = overlap_scores(
                np.asarray(pred_target_region, dtype=bool), _dilate_image(true_img, target)
            )
    if gt_sym is not None:
        es, evs = pointwise_geodesic_error(pred, gt_sym, target, rows=rows, normalize=normalize, dist_rows=(src, D))
        common, ia, ib = np.intersect1d(ev, evs, return_indices=True)
        both = np.minimum(err[ia], es[ib])
        out["mean_error_symmetric"] = float(both.mean()) if both.size else float("nan")
        out["flip_fraction"] = float(np.mean(es[ib] < err[ia])) if both.size else float("nan")
    return out


def _dilate_image(mask: np.ndarray, target: Shape) -> np.ndarray:
    """The gt image of a partial map misses target vertices between hit ones; close it by one ring."""
    m_int = target.original_to_internal_indices(np.flatnonzero(mask))
    inner = np.zeros(target.n_vertices, dtype=bool)
    inner[m_int[m_int >= 0]] = True
    e = target.edges
    grown = inner.copy()
    grown[e[inner[e[:, 0]], 1]] = True
    grown[e[inner[e[:, 1]], 0]] = True
    # one dilation then one erosion-free closing is enough at matching densities
    return target.values_to_original(grown, fill=0.0).astype(bool) | mask

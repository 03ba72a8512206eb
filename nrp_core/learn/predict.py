"""Prediction without torch: a shape -> a :class:`~nrp_core.maps.Map` onto the model's reference.

``map`` = the most probable reference vertex, ``topk_index``/``topk_prob`` = the ``k``
best with their softmax probabilities, ``confidence`` = the top probability. Indices are
in the user's original vertex order of the shape; the reference indices are those of the
reference mesh the model was trained on (original order of its file).
"""

from __future__ import annotations

import time

import numpy as np

from nrp_core.errors import NRPInputError
from nrp_core.fmaps.detect import BOUNDARY_RATIO, boundary_ratio
from nrp_core.learn.features import FeatureSpec, shape_features
from nrp_core.learn.model import LearnedModel, forward_numpy, forward_topk
from nrp_core.learn.patches import PatchSpec, patch_operator
from nrp_core.learn.refine import partial_zoomout_refine, zoomout_refine
from nrp_core.limits import require_min_vertices
from nrp_core.maps import Map
from nrp_core.mesh.shape import Shape


def _inputs(model: LearnedModel, shape: Shape, cache) -> tuple[dict, object]:
    """The features (and the patch operator, for IC layers) of ``shape``."""
    if shape.is_point_cloud:
        raise NRPInputError(
            f"'{shape.name}' is a point cloud (no faces); the learned matcher needs a triangle surface. "
            "Fix: reconstruct a surface first (e.g. Poisson reconstruction in MeshLab or Blender)."
        )
    feats = shape_features(shape, FeatureSpec.from_dict(model.config["features"]), cache=cache)
    P = patch_operator(shape, PatchSpec.from_dict(model.config["patches"]), cache=cache) if model.uses_patches else None
    return feats, P


def predict_logits(model: LearnedModel, shape: Shape, *, cache=None) -> tuple[np.ndarray, dict]:
    """``(logits (n_internal, n_reference) float32, timings)`` for ``shape``'s internal vertices."""
    require_min_vertices(shape, "prediction")
    t0 = time.perf_counter()
    feats, P = _inputs(model, shape, cache)
    t1 = time.perf_counter()
    logits = forward_numpy(model, feats, P)
    t2 = time.perf_counter()
    return logits, {"time_features_s": t1 - t0, "time_network_s": t2 - t1}


def predict_map(
    model: LearnedModel,
    shape: Shape,
    *,
    k: int = 5,
    cache=None,
    source_name: str = "",
    refine_reference: Shape | None = None,
    refine_mode: str = "auto",
) -> Map:
    """The map file of ``shape`` onto the reference (see module doc); ``meta`` has timings.

    ``refine_reference``: the model's reference mesh; when given, the hard ``map`` is refined
    (:mod:`nrp_core.learn.refine`): ``refine_mode`` ``"full"`` ZoomOut (complete shapes),
    ``"partial"`` the part-to-whole rectangular ZoomOut (incomplete scans), ``"auto"`` the
    partial one when the shape has a long boundary
    (:func:`nrp_core.fmaps.detect.boundary_ratio` above ``BOUNDARY_RATIO``); ``topk_*`` and
    ``confidence`` stay the network's, the unrefined map is kept in the extra key
    ``map_network`` and ``meta["refine"]`` names the refinement used.
    """
    if refine_mode not in ("auto", "full", "partial"):
        raise NRPInputError(f"unknown refine mode '{refine_mode}'. Fix: 'auto', 'full' or 'partial'.")
    require_min_vertices(shape, "prediction")
    t0 = time.perf_counter()
    feats, P = _inputs(model, shape, cache)
    t1 = time.perf_counter()
    idx, prob = forward_topk(model, feats, P, k)  # network + softmax top-k, fused
    times = {"time_features_s": t1 - t0, "time_network_s": time.perf_counter() - t1}
    extras = {}
    if refine_reference is not None:
        if refine_reference.n_vertices != model.n_reference:
            raise NRPInputError(
                f"the refinement reference has {refine_reference.n_vertices} vertices but the model maps onto "
                f"{model.n_reference}. Fix: pass the mesh the model was trained on ('{model.config.get('reference')}')."
            )
        t2 = time.perf_counter()
        spec = FeatureSpec.from_dict(model.config["features"])
        ref_i = refine_reference.original_to_internal
        T_int = ref_i[idx[:, 0]]
        mode = refine_mode
        if mode == "auto":
            mode = "partial" if boundary_ratio(shape) > BOUNDARY_RATIO else "full"
        f_ref = shape_features(refine_reference, spec, cache=cache)
        if mode == "partial":
            T_ref = partial_zoomout_refine(
                T_int,
                prob[:, 0],
                feats,
                f_ref,
                shape.area,
                refine_reference.area,
                shape.vertices,
                refine_reference.vertices,
            )
        else:
            T_ref = zoomout_refine(T_int, prob[:, 0], feats, f_ref, shape.vertices, refine_reference.vertices)
        times["refine"] = mode
        net_map = idx[:, 0].copy()
        idx = idx.copy()
        idx_hard = refine_reference.internal_to_original[T_ref]
        times["time_refine_s"] = time.perf_counter() - t2
        extras["map_network"] = None  # filled below in original order
    else:
        idx_hard = idx[:, 0]
    n_o = shape.n_original
    o2i = shape.original_to_internal
    ok = o2i >= 0
    tgt = np.full(n_o, -1, dtype=np.int64)
    conf = np.zeros(n_o, dtype=np.float32)
    ti = np.full((n_o, idx.shape[1]), -1, dtype=np.int64)
    tp = np.zeros((n_o, idx.shape[1]), dtype=np.float32)
    ti[ok], tp[ok] = idx[o2i[ok]], prob[o2i[ok]]
    tgt[ok], conf[ok] = idx_hard[o2i[ok]], tp[ok, 0]
    if "map_network" in extras:
        mn = np.full(n_o, -1, dtype=np.int64)
        mn[ok] = net_map[o2i[ok]]
        extras["map_network"] = mn
    times["time_total_s"] = time.perf_counter() - t0
    meta = {
        "method": "learned",
        "arch": model.config.get("arch"),
        "reference": model.config.get("reference"),
        "k": int(idx.shape[1]),
        "refined": refine_reference is not None,
        **times,
    }
    return Map(tgt, conf, source_name or shape.name, str(model.config.get("reference", "")), meta, ti, tp, extras)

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
from nrp_core.learn.features import FeatureSpec, shape_features
from nrp_core.learn.model import LearnedModel, forward_numpy, softmax_topk
from nrp_core.learn.patches import PatchSpec, patch_operator
from nrp_core.maps import Map
from nrp_core.mesh.shape import Shape


def predict_logits(model: LearnedModel, shape: Shape, *, cache=None) -> tuple[np.ndarray, dict]:
    """``(logits (n_internal, n_reference) float32, timings)`` for ``shape``'s internal vertices."""
    if shape.is_point_cloud:
        raise NRPInputError(f"'{shape.name}' is a point cloud (no faces); the learned matcher needs a triangle surface. "
                            "Fix: reconstruct a surface first (e.g. Poisson reconstruction in MeshLab or Blender).")
    t0 = time.perf_counter()
    feats = shape_features(shape, FeatureSpec.from_dict(model.config["features"]), cache=cache)
    P = patch_operator(shape, PatchSpec.from_dict(model.config["patches"]), cache=cache) if model.uses_patches else None
    t1 = time.perf_counter()
    logits = forward_numpy(model, feats, P)
    t2 = time.perf_counter()
    return logits, {"time_features_s": t1 - t0, "time_network_s": t2 - t1}


def predict_map(model: LearnedModel, shape: Shape, *, k: int = 5, cache=None, source_name: str = "") -> Map:
    """The map file of ``shape`` onto the reference (see module doc); ``meta`` has timings."""
    t0 = time.perf_counter()
    logits, times = predict_logits(model, shape, cache=cache)
    t1 = time.perf_counter()
    idx, prob = softmax_topk(logits, k)
    t_soft = time.perf_counter() - t1
    n_o = shape.n_original
    o2i = shape.original_to_internal
    ok = o2i >= 0
    tgt = np.full(n_o, -1, dtype=np.int64)
    conf = np.zeros(n_o, dtype=np.float32)
    ti = np.full((n_o, idx.shape[1]), -1, dtype=np.int64)
    tp = np.zeros((n_o, idx.shape[1]), dtype=np.float32)
    ti[ok], tp[ok] = idx[o2i[ok]], prob[o2i[ok]]
    tgt[ok], conf[ok] = ti[ok, 0], tp[ok, 0]
    times["time_softmax_topk_s"] = t_soft
    times["time_total_s"] = time.perf_counter() - t0
    meta = {"method": "learned", "arch": model.config.get("arch"), "reference": model.config.get("reference"),
            "k": int(idx.shape[1]), **times}
    return Map(tgt, conf, source_name or shape.name, str(model.config.get("reference", "")), meta, ti, tp)

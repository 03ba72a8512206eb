"""Learned correspondence to a reference shape.

Modules: :mod:`~nrp_core.learn.data` (labelled training shapes), :mod:`~nrp_core.learn.features`
(cached SHOT/WKS/eigenbasis inputs), :mod:`~nrp_core.learn.patches` (geodesic-polar patch
operators), :mod:`~nrp_core.learn.model` (model file and numpy forward pass),
:mod:`~nrp_core.learn.architectures`, :mod:`~nrp_core.learn.predict` (shape -> Map),
:mod:`~nrp_core.learn.incomplete` (deterministic holes and cuts), :mod:`~nrp_core.learn.training`
and :mod:`~nrp_core.learn.train_torch` (the only module that imports torch, lazily).
Nothing here imports torch at import time.
"""

from nrp_core.learn.features import FeatureSpec, shape_features
from nrp_core.learn.model import LearnedModel, forward_numpy, softmax_topk
from nrp_core.learn.patches import PatchSpec, patch_operator
from nrp_core.learn.predict import predict_map

__all__ = [
    "FeatureSpec",
    "LearnedModel",
    "PatchSpec",
    "forward_numpy",
    "patch_operator",
    "predict_map",
    "shape_features",
    "softmax_topk",
]

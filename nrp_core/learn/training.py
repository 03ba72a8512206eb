"""From labelled meshes to a trained :class:`~nrp_core.learn.model.LearnedModel` (torch needed only here, lazily)."""

from __future__ import annotations

import os
from typing import Callable, Sequence

import numpy as np

from nrp_core.errors import NRPInputError
from nrp_core.learn.architectures import ARCHITECTURES
from nrp_core.learn.data import LabelledShape
from nrp_core.learn.features import FeatureSpec, shape_features
from nrp_core.learn.patches import PatchSpec, patch_operator
from nrp_core.mesh import load_shape


def make_config(arch: str, spec: FeatureSpec, n_reference: int, reference: str, patch_spec: PatchSpec | None = None,
                **arch_kwargs) -> dict:
    """The model config (see :mod:`nrp_core.learn.model`) for one of :data:`ARCHITECTURES`."""
    if arch not in ARCHITECTURES:
        raise NRPInputError(f"unknown architecture '{arch}'. Fix: one of {sorted(ARCHITECTURES)}.")
    if arch == "gcnn":
        patch_spec = patch_spec or PatchSpec()
        arch_kwargs = {"n_rho": patch_spec.n_rho, "n_theta": patch_spec.n_theta, **arch_kwargs}
    layers = ARCHITECTURES[arch](spec.n_inputs, int(n_reference), **arch_kwargs)
    cfg = {"arch": arch, "features": spec.to_dict(), "n_reference": int(n_reference), "reference": str(reference), "layers": layers}
    if any(L["type"] == "ic" for L in layers):
        cfg["patches"] = (patch_spec or PatchSpec()).to_dict()
    return cfg


def load_samples(items: Sequence[LabelledShape], spec: FeatureSpec, patch_spec: PatchSpec | None, *, cache=None,
                 log: Callable[[str], None] | None = None):
    """Features (and patch operators) of each labelled mesh as training samples (labels in internal order)."""
    from nrp_core.learn.train_torch import Sample

    out = []
    for k, it in enumerate(items):
        shape = load_shape(it.mesh, name=it.name)
        lab = np.asarray(it.labels, dtype=np.int64)
        if lab.shape != (shape.n_original,):
            raise NRPInputError(f"'{it.name}' has {shape.n_original} vertices but {lab.size} labels. Fix: one label per vertex (-1 none).")
        feats = shape_features(shape, spec, cache=cache)
        P = patch_operator(shape, patch_spec, cache=cache) if patch_spec is not None else None
        out.append(Sample(feats, lab[shape.internal_to_original], P))
        if log and (k + 1) % 10 == 0:
            log(f"features: {k + 1}/{len(items)} shapes")
    return out


def train_model(items: Sequence[LabelledShape], n_reference: int, reference: str, *, arch: str = "diffusion",
                spec: FeatureSpec = FeatureSpec(), patch_spec: PatchSpec | None = None, epochs: int = 10,
                lr: float = 1e-3, n_rows: int = 2000, seed: int = 0, threads: int = 1, time_limit_s: float | None = None,
                cache=None, log: Callable[[str], None] | None = None, arch_kwargs: dict | None = None):
    """Train a model on labelled meshes; returns ``(LearnedModel, record)`` (record: times, losses, threads)."""
    import time

    from nrp_core.learn.train_torch import train

    cfg = make_config(arch, spec, n_reference, reference, patch_spec, **(arch_kwargs or {}))
    ps = PatchSpec.from_dict(cfg["patches"]) if "patches" in cfg else None
    t0 = time.perf_counter()
    samples = load_samples(items, spec, ps, cache=cache, log=log)
    t_feat = time.perf_counter() - t0
    model, rec = train(samples, cfg, epochs=epochs, lr=lr, n_rows=n_rows, seed=seed, threads=threads,
                       time_limit_s=time_limit_s, log=log)
    rec["features_time_s"] = t_feat
    model.config["training"] = rec
    return model, rec

"""From labelled meshes to a trained :class:`~nrp_core.learn.model.LearnedModel` (torch needed only here, lazily)."""

from __future__ import annotations

import time
from typing import Callable, Sequence

import numpy as np

from nrp_core.errors import NRPInputError
from nrp_core.learn.architectures import ARCHITECTURES
from nrp_core.learn.data import LabelledShape
from nrp_core.learn.features import FeatureSpec, shape_features
from nrp_core.learn.incomplete import make_incomplete, training_schedule
from nrp_core.learn.model import LearnedModel
from nrp_core.learn.patches import PatchSpec, patch_operator
from nrp_core.learn.train_torch import Sample, train
from nrp_core.mesh import load_shape


def make_config(
    arch: str, spec: FeatureSpec, n_reference: int, reference: str, patch_spec: PatchSpec | None = None, **arch_kwargs
) -> dict:
    """The model config (see :mod:`nrp_core.learn.model`) for one of :data:`ARCHITECTURES`."""
    if arch not in ARCHITECTURES:
        raise NRPInputError(f"unknown architecture '{arch}'. Fix: one of {sorted(ARCHITECTURES)}.")
    if arch == "gcnn":
        patch_spec = patch_spec or PatchSpec()
        arch_kwargs = {"n_rho": patch_spec.n_rho, "n_theta": patch_spec.n_theta, **arch_kwargs}
    layers = ARCHITECTURES[arch](spec.n_inputs, int(n_reference), **arch_kwargs)
    cfg = {
        "arch": arch,
        "features": spec.to_dict(),
        "n_reference": int(n_reference),
        "reference": str(reference),
        "layers": layers,
    }
    if any(L["type"] == "ic" for L in layers):
        cfg["patches"] = (patch_spec or PatchSpec()).to_dict()
    return cfg


def load_samples(
    items: Sequence[LabelledShape],
    spec: FeatureSpec,
    patch_spec: PatchSpec | None,
    *,
    cache=None,
    incomplete_copies: int = 0,
    log: Callable[[str], None] | None = None,
):
    """Features (and patch operators) of each labelled mesh as training samples (labels in internal order).

    ``incomplete_copies``: that many extra samples per mesh, incomplete versions made by
    :func:`nrp_core.learn.incomplete.make_incomplete` on :func:`~nrp_core.learn.incomplete.training_schedule`
    (features computed on the piece, as prediction does on a scan with holes or a cut).
    """

    def sample(shape, lab):
        feats = shape_features(shape, spec, cache=cache)
        P = patch_operator(shape, patch_spec, cache=cache) if patch_spec is not None else None
        return Sample(feats, lab[shape.internal_to_original], P)

    out, shapes = [], []
    for k, it in enumerate(items):
        shape = load_shape(it.mesh, name=it.name)
        lab = np.asarray(it.labels, dtype=np.int64)
        if lab.shape != (shape.n_original,):
            raise NRPInputError(
                f"'{it.name}' has {shape.n_original} vertices but {lab.size} labels. Fix: one label per vertex (-1 none)."
            )
        out.append(sample(shape, lab))
        shapes.append((shape, lab))
        if log and (k + 1) % 10 == 0:
            log(f"features: {k + 1}/{len(items)} shapes")
    for q, (j, frac, kind, seed) in enumerate(training_schedule(len(items), incomplete_copies)):
        shape, lab = shapes[j]
        piece = make_incomplete(shape, frac, kind, seed)
        out.append(sample(piece.shape, lab[piece.kept]))
        if log and (q + 1) % 20 == 0:
            log(f"incomplete features: {q + 1}/{len(items) * incomplete_copies} pieces")
    return out


def train_model(
    items: Sequence[LabelledShape],
    n_reference: int,
    reference: str,
    *,
    arch: str = "diffusion",
    spec: FeatureSpec = FeatureSpec(),
    patch_spec: PatchSpec | None = None,
    epochs: int = 10,
    lr: float = 1e-3,
    n_rows: int = 2000,
    seed: int = 0,
    threads: int = 1,
    time_limit_s: float | None = None,
    cache=None,
    log: Callable[[str], None] | None = None,
    arch_kwargs: dict | None = None,
    incomplete_copies: int = 0,
    init: LearnedModel | None = None,
    lr_schedule: str = "constant",
):
    """Train a model on labelled meshes; returns ``(LearnedModel, record)`` (record: times, losses, threads).

    ``init``: a trained model to start from (fine-tuning; its config, features and layers
    are kept and ``arch``/``spec``/``patch_spec`` are ignored; its own training record is
    kept under ``record["init"]`` and ``record["total_train_time_s"]`` adds both).
    ``incomplete_copies``: incomplete versions per mesh added to the samples (see :func:`load_samples`).
    """
    if init is not None:
        cfg = {k: v for k, v in init.config.items() if k not in ("training", "format", "version")}
        if int(cfg["n_reference"]) != int(n_reference):
            raise NRPInputError(
                f"the initial model maps onto {cfg['n_reference']} reference vertices, the labels onto "
                f"{n_reference}. Fix: start from a model trained on this reference."
            )
        spec = FeatureSpec.from_dict(cfg["features"])
    else:
        cfg = make_config(arch, spec, n_reference, reference, patch_spec, **(arch_kwargs or {}))
    ps = PatchSpec.from_dict(cfg["patches"]) if "patches" in cfg else None
    t0 = time.perf_counter()
    samples = load_samples(items, spec, ps, cache=cache, incomplete_copies=incomplete_copies, log=log)
    t_feat = time.perf_counter() - t0
    model, rec = train(
        samples,
        cfg,
        epochs=epochs,
        lr=lr,
        n_rows=n_rows,
        seed=seed,
        threads=threads,
        time_limit_s=time_limit_s,
        log=log,
        init=init,
        lr_schedule=lr_schedule,
    )
    rec["features_time_s"] = t_feat
    rec["incomplete_copies"] = int(incomplete_copies)
    if init is not None:
        prev = init.config.get("training") or {}
        rec["init"] = prev
        rec["total_train_time_s"] = rec["train_time_s"] + float(
            prev.get("total_train_time_s", prev.get("train_time_s", 0.0))
        )
    model.config["training"] = rec
    return model, rec

"""The checks of a learned model's JSON config, before any parameter is looked at.

A model file comes from disk and may be edited, truncated or foreign: every field the
forward pass, the feature and patch code read is checked here for its type and range,
and the layers for their chaining, so that a bad file is one
:class:`~nrp_core.errors.NRPInputError` naming the field and the fix, never a
``KeyError``/``TypeError`` from deep inside :func:`~nrp_core.learn.model.forward_numpy`.
See :mod:`nrp_core.learn.model` for the format.
"""

from __future__ import annotations

import math
from typing import Any

from nrp_core.errors import NRPInputError

FIX = "Fix: retrain the model with this version of nrp ('nrp train'), or pass the file 'nrp train' wrote."

#: Fields each layer type needs, all whole numbers >= 1.
LAYER_FIELDS = {
    "fc": ("in", "out"),
    "classifier": ("in", "out"),
    "ic": ("in", "out", "n_rho", "n_theta"),
    "diffusion": ("width",),
}


def _bad(where: str, what: str) -> NRPInputError:
    return NRPInputError(f"'{where}': {what}. {FIX}")


def _whole(d: dict, key: str, where: str, label: str, minimum: int = 1) -> int:
    """``d[key]`` as an int >= ``minimum``; JSON booleans, strings and fractions are refused."""
    if key not in d:
        raise _bad(where, f"{label} has no '{key}'")
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or (isinstance(v, float) and not v.is_integer()):
        raise _bad(where, f"{label} '{key}' must be a whole number, found {v!r}")
    if v < minimum:
        raise _bad(where, f"{label} '{key}' must be at least {minimum}, found {v!r}")
    return int(v)


def _number(d: dict, key: str, where: str, label: str, *, minimum: float = 0.0, positive: bool = False) -> float:
    if key not in d:
        raise _bad(where, f"{label} has no '{key}'")
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise _bad(where, f"{label} '{key}' must be a finite number, found {v!r}")
    if v < minimum or (positive and v <= 0):
        raise _bad(where, f"{label} '{key}' must be {'above' if positive else 'at least'} {minimum:g}, found {v!r}")
    return float(v)


def _flag(d: dict, key: str, where: str, label: str) -> None:
    if key in d and not isinstance(d[key], bool) and not (isinstance(d[key], int) and d[key] in (0, 1)):
        raise _bad(where, f"{label} '{key}' must be true or false, found {d[key]!r}")


def check_config(c: Any, where: str, *, newest_version: int, model_format: str) -> None:
    """Raise :class:`NRPInputError` naming the first bad field of the model config ``c`` (a dict from JSON).

    Checked: ``format``; ``version`` (a whole number, not newer than ``newest_version``);
    ``n_reference``; ``features`` (``shot_radius``, ``n_wks``, ``n_eig``); ``layers`` (a list of
    objects with a known ``type`` and its :data:`LAYER_FIELDS`, chained ``out`` -> ``in``,
    the first taking the features' channels, a classifier over ``n_reference`` last and only
    last); ``patches`` (``radius``, ``n_rho``, ``n_theta``, equal to every ``ic`` layer's) when
    an ``ic`` layer is present.
    """
    if not isinstance(c, dict):
        raise _bad(where, f"the config is {type(c).__name__}, not a JSON object; this is not an nrp learned model")
    if c.get("format") != model_format:
        raise _bad(where, f"this is not an nrp learned model (format {c.get('format')!r})")
    version = _whole(c, "version", where, "the config")
    if version > newest_version:
        raise NRPInputError(
            f"'{where}' was written by a newer nrp (model version {version}, this nrp reads up to "
            f"{newest_version}). Fix: update nrp."
        )
    n_reference = _whole(c, "n_reference", where, "the config")
    feats = c.get("features")
    if not isinstance(feats, dict):
        raise _bad(
            where,
            "the config has no 'features' object (shot_radius, n_wks, n_eig)"
            if feats is None
            else f"'features' must be an object, found {feats!r}",
        )
    shot_radius = _number(feats, "shot_radius", where, "'features'")
    n_wks = _whole(feats, "n_wks", where, "'features'", minimum=0)
    _whole(feats, "n_eig", where, "'features'")
    n_inputs = (352 if shot_radius > 0 else 0) + n_wks
    if n_inputs == 0:
        raise _bad(where, "'features' selects no input (shot_radius 0 and n_wks 0)")
    layers = c.get("layers")
    if not isinstance(layers, list) or not layers:
        raise _bad(
            where,
            "the config has no 'layers' list"
            if not layers
            else f"'layers' must be a list, found {type(layers).__name__}",
        )
    width = n_inputs
    ic_bins = set()
    for i, L in enumerate(layers):
        label = f"layer {i}"
        if not isinstance(L, dict):
            raise _bad(where, f"{label} is {type(L).__name__} {L!r}, not an object with a 'type'")
        t = L.get("type")
        if t not in LAYER_FIELDS:
            raise _bad(where, f"{label} has the unknown type {t!r} (known: {', '.join(LAYER_FIELDS)})")
        label = f"layer {i} ({t})"
        vals = {k: _whole(L, k, where, label) for k in LAYER_FIELDS[t]}
        for key in ("bn", "relu"):
            _flag(L, key, where, label)
        if L.get("bn_mode", "shape") not in ("shape", "running"):
            raise _bad(where, f"{label} 'bn_mode' must be 'shape' or 'running', found {L.get('bn_mode')!r}")
        if "dropout" in L:
            _number(L, "dropout", where, label)
        cin = vals.get("in", vals.get("width"))
        if cin != width:
            raise _bad(
                where,
                f"{label} takes {cin} channels but "
                + (f"the features have {width}" if i == 0 else f"layer {i - 1} gives {width}"),
            )
        width = vals.get("out", vals.get("width"))
        if t == "ic":
            ic_bins.add((vals["n_rho"], vals["n_theta"]))
        if t == "classifier" and i != len(layers) - 1:
            raise _bad(where, f"{label}: the classifier must be the last layer")
    if layers[-1].get("type") != "classifier" or width != n_reference:
        raise _bad(
            where,
            f"the last layer must be a classifier over the {n_reference} reference vertices "
            f"('n_reference'), found {layers[-1].get('type')!r} with {width} outputs",
        )
    if ic_bins:
        patches = c.get("patches")
        if not isinstance(patches, dict):
            raise _bad(
                where,
                "the model has intrinsic-convolution (ic) layers but no 'patches' object (radius, n_rho, n_theta)",
            )
        _number(patches, "radius", where, "'patches'", positive=True)
        bins = (_whole(patches, "n_rho", where, "'patches'"), _whole(patches, "n_theta", where, "'patches'"))
        if ic_bins != {bins}:
            raise _bad(where, f"the ic layers use (n_rho, n_theta) {sorted(ic_bins)} but 'patches' gives {bins}")

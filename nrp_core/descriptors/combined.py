"""Weighted concatenation of per-vertex descriptor blocks (SHOT, HKS, WKS, curvature, ...).

``combined_descriptor(shape, spec={'shot': 1, 'hks': 1, 'geodesic': 0.5}, params={...})``
computes each block with its own module (imported lazily, so a missing optional block
costs nothing until asked for), normalises it, multiplies it by its weight and
concatenates the blocks in ``spec`` order.

Normalisation (``normalize=``)
------------------------------
- ``'zscore'`` (default): every column to zero mean and unit standard deviation over
  the shape's vertices (constant columns become 0), then the block is divided by
  ``sqrt(number of non-constant columns)``, so its root-mean-square row norm is exactly
  1 and a block's influence on Euclidean nearest-neighbour matching is set by its weight
  alone, not by its dimension (SHOT 352 vs HKS 16) or units. Per-shape statistics: fine
  for full shapes; for a small partial piece use ``'rms'``.
- ``'rms'``: the block is only divided by its RMS row norm (no centring, one scalar per
  block), which keeps the relative geometry of rows.
- ``'none'``: raw values times the weight.

After normalisation block ``b`` has RMS row norm ``weight_b`` (``'zscore'``/``'rms'``).
"""

from __future__ import annotations

import importlib
from typing import Callable, Mapping, NamedTuple

import numpy as np

from nrp_core.errors import NRPInputError
from nrp_core.mesh.shape import Shape

# block name -> (module, candidate function names); first importable one is used
BLOCKS: dict[str, tuple[str, tuple[str, ...]]] = {
    "shot": ("nrp_core.descriptors.shot", ("shot",)),
    "hks": ("nrp_core.descriptors.hks", ("hks", "heat_kernel_signature", "hks_descriptor")),
    "wks": ("nrp_core.descriptors.wks", ("wks", "wave_kernel_signature", "wks_descriptor")),
    "curvature": ("nrp_core.descriptors.curvature", ("curvature_descriptor", "curvature", "curvatures")),
    "geodesic": ("nrp_core.descriptors.geodesic", ("geodesic_descriptor",)),
    "eigenvalue": (
        "nrp_core.descriptors.eigenvalue",
        ("eigenvalue_descriptor", "eigenvalue", "eigenvalues", "eigenvalue_signature"),
    ),
}
NORMALIZATIONS = ("zscore", "rms", "none")


class CombinedDescriptor(NamedTuple):
    """``values (n, d) float64`` and ``blocks``: block name -> column ``slice`` (spec order)."""

    values: np.ndarray
    blocks: dict[str, slice]


def block_function(name: str) -> Callable[..., np.ndarray]:
    """The function computing block ``name``; a clear error when it does not exist yet."""
    if name not in BLOCKS:
        raise NRPInputError(f"unknown descriptor block {name!r}. Fix: use some of {sorted(BLOCKS)}.")
    module_name, candidates = BLOCKS[name]
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name is not None and not module_name.startswith(exc.name):
            raise  # the module exists but one of its own imports is missing
        raise NRPInputError(
            f"descriptor block {name!r} is not available: module {module_name} does not exist "
            "in this installation. Fix: drop it from the spec (or set its weight to 0), or "
            "update nrp."
        ) from exc
    for fn in candidates:
        if callable(getattr(module, fn, None)):
            return getattr(module, fn)
    raise NRPInputError(
        f"descriptor block {name!r}: {module_name} has none of the functions {candidates}. "
        "Fix: drop the block from the spec, or update nrp."
    )


def normalize_block(x: np.ndarray, method: str = "zscore") -> np.ndarray:
    """``(n, d) float64`` block normalised as described in the module doc."""
    if method not in NORMALIZATIONS:
        raise NRPInputError(f"unknown normalisation {method!r}. Fix: use one of {NORMALIZATIONS}.")
    x = np.asarray(x, dtype=np.float64)
    if method == "none":
        return x.copy()
    if method == "rms":
        rms = float(np.sqrt(np.mean(np.sum(x**2, axis=1))))
        return x / rms if rms > 0 else np.zeros_like(x)
    mu = x.mean(axis=0)
    sd = x.std(axis=0)
    scale = np.max(np.abs(x)) if x.size else 0.0
    live = sd > 1e-12 * max(scale, 1e-300)
    out = np.zeros_like(x)
    if np.any(live):
        out[:, live] = (x[:, live] - mu[live]) / sd[live] / np.sqrt(live.sum())
    return out


def combined_descriptor(
    shape: Shape,
    spec: Mapping[str, float],
    params: Mapping[str, Mapping[str, object]] | None = None,
    *,
    normalize: str = "zscore",
) -> CombinedDescriptor:
    """Weighted, per-block normalised concatenation of descriptor blocks.

    ``spec``: block name -> weight >= 0 (0 skips the block), e.g.
    ``{'shot': 1.0, 'hks': 1.0, 'wks': 1.0, 'curvature': 0.5, 'geodesic': 0.5,
    'eigenvalue': 0.5}``; ``params``: block name -> keyword arguments for that block's
    function. Returns :class:`CombinedDescriptor` ``(values (n, d) float64, blocks)``;
    ``values[:, blocks['hks']]`` is the weighted, normalised HKS block.
    """
    params = dict(params or {})
    unknown = set(params) - set(spec)
    if unknown:
        raise NRPInputError(
            f"params given for blocks not in spec: {sorted(unknown)}. Fix: add them to spec or drop them."
        )
    if normalize not in NORMALIZATIONS:
        raise NRPInputError(f"unknown normalisation {normalize!r}. Fix: use one of {NORMALIZATIONS}.")
    parts: list[np.ndarray] = []
    blocks: dict[str, slice] = {}
    col = 0
    for name, weight in spec.items():
        try:
            w = float(weight)
        except (TypeError, ValueError) as exc:
            raise NRPInputError(f"weight of block {name!r} must be a number, got {weight!r}. Fix: e.g. 1.0.") from exc
        if not np.isfinite(w) or w < 0:
            raise NRPInputError(f"weight of block {name!r} must be finite and >= 0, got {weight}. Fix: e.g. 1.0.")
        if name not in BLOCKS:
            raise NRPInputError(f"unknown descriptor block {name!r}. Fix: use some of {sorted(BLOCKS)}.")
        if w == 0:
            continue  # skipped blocks are never imported
        fn = block_function(name)
        x = fn(shape, **dict(params.get(name, {})))
        if isinstance(x, tuple):  # e.g. (values, info)
            x = x[0]
        x = np.asarray(x, dtype=np.float64)
        if x.ndim == 1:
            x = x[:, None]
        if x.ndim != 2 or x.shape[0] != shape.n_vertices:
            raise ValueError(f"descriptor block {name!r} returned shape {x.shape}, expected ({shape.n_vertices}, d)")
        if not np.all(np.isfinite(x)):
            raise ValueError(f"descriptor block {name!r} returned non-finite values on '{shape.name}'")
        parts.append(w * normalize_block(x, normalize))
        blocks[name] = slice(col, col + x.shape[1])
        col += x.shape[1]
    if not parts:
        raise NRPInputError(
            "the descriptor spec selects no block (all weights 0 or empty). Fix: give a block a weight > 0."
        )
    return CombinedDescriptor(np.concatenate(parts, axis=1), blocks)

"""A learned correspondence model: a JSON layer list plus named float32 arrays, and its numpy forward pass.

File format (``.npz``, read with ``allow_pickle=False``): key ``config`` holds the JSON
(``format``, ``version``, ``features`` (a :class:`~nrp_core.learn.features.FeatureSpec`),
``patches`` (a :class:`~nrp_core.learn.patches.PatchSpec`, when IC layers are used),
``n_reference``, ``reference``, ``layers``, ``training``); every other key is one
parameter array named ``"<layer index>.<name>"``.

Layers (``x`` is ``(n, c)`` float32, one row per vertex):

- ``fc`` (``in``, ``out``, ``bn``, ``relu``, ``dropout``): ``x W + b`` (``W (in, out)``), then
  batch norm with the running statistics (``bn_gamma, bn_beta, bn_mean, bn_var``, eps 1e-5),
  then ReLU. Dropout acts in training only.
- ``ic`` (``in``, ``out``, ``n_rho``, ``n_theta``, ``bn``, ``relu``, ``dropout``): intrinsic
  convolution over geodesic-polar patches (Masci et al. 2015, the IC layer of Huang et al.'s GCNN):
  ``y_i = max_s sum_{r,t} X_i[r, t] W[r, (t + s) mod T] + b`` where ``X_i[r, t] = (P x)`` is
  the patch of vertex ``i`` (``P`` from :func:`~nrp_core.learn.patches.patch_operator`) and
  the maximum runs over the ``T`` rotations; ``W (R, T, in, out)``; then bn / ReLU as ``fc``.
- ``diffusion`` (``width``, ``dropout``): a DiffusionNet-style block (Sharp et al. 2022):
  ``d = Phi (exp(-lam t) * (Phi^T M x))`` with a learned time ``t (width,)`` per channel
  (``|t|`` used), then ``x + relu([x, d] W1 + b1) W2 + b2``.
- ``classifier`` (``in``, ``out`` = n_reference): logits ``x W + b``.
"""

from __future__ import annotations

import json
import os
import zipfile
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from nrp_core.errors import NRPInputError
from nrp_core.fileio import save_npz_deterministic
from nrp_core.input_files import check_input_file
from nrp_core.learn.model_config import check_config

FORMAT = "nrp-learned-correspondence"
VERSION = 1
BN_EPS = 1e-5
LAYER_TYPES = ("fc", "ic", "diffusion", "classifier")


@dataclass
class LearnedModel:
    """``config`` (JSON-ready dict, see module doc) and ``params`` (name -> float32 array)."""

    config: dict
    params: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def layers(self) -> list[dict]:
        return self.config["layers"]

    @property
    def n_reference(self) -> int:
        return int(self.config["n_reference"])

    @property
    def n_inputs(self) -> int:
        return int(self.layers[0]["in"])

    @property
    def uses_patches(self) -> bool:
        return any(L["type"] == "ic" for L in self.layers)

    def p(self, i: int, name: str) -> np.ndarray:
        return self.params[f"{i}.{name}"]

    # ------------------------------------------------------------------ I/O
    def save(self, path: str | os.PathLike) -> None:
        """Write the model atomically as ``.npz`` (no pickled objects)."""
        arrays = {"config": np.array(json.dumps(self.config, sort_keys=True))}
        arrays.update({k: np.asarray(v, dtype=np.float32) for k, v in self.params.items()})
        save_npz_deterministic(path, arrays)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "LearnedModel":
        """Read and validate a model file; any problem is one :class:`NRPInputError` with the fix."""
        fix = "Fix: train one with 'nrp train ... -o MODEL.npz' (or pass the right file)."
        p = check_input_file(path, "model")
        try:
            with np.load(p, allow_pickle=False) as z:
                if "config" not in z.files:
                    raise NRPInputError(f"'{p}' is not an nrp learned model (no 'config' entry). {fix}")
                config = json.loads(str(z["config"]))  # a config nested too deeply: RecursionError below
                params = {k: np.array(z[k], dtype=np.float32) for k in z.files if k != "config"}
        except NRPInputError:
            raise
        except (OSError, ValueError, zipfile.BadZipFile, EOFError, KeyError, RecursionError) as exc:
            raise NRPInputError(
                f"cannot read model '{p}': the file is corrupt ({type(exc).__name__}: {exc}). {fix}"
            ) from None
        m = cls(config, params)
        m.validate(str(p))
        return m

    def validate(self, where: str = "model") -> None:
        """Check the config (:func:`~nrp_core.learn.model_config.check_config`: every field's type,
        range and the layer chaining) and every parameter's shape; raise :class:`NRPInputError`
        naming the first problem."""
        fix = "Fix: retrain the model with this version of nrp ('nrp train')."
        check_config(self.config, where, newest_version=VERSION, model_format=FORMAT)
        layers = self.config["layers"]
        for i, shapes in enumerate(expected_shapes(layers)):
            for name, shp in shapes.items():
                a = self.params.get(f"{i}.{name}")
                if a is None or tuple(a.shape) != tuple(shp) or not np.all(np.isfinite(a)):
                    got = None if a is None else tuple(a.shape)
                    raise NRPInputError(
                        f"'{where}': parameter '{i}.{name}' is missing, non-finite or of shape {got}, "
                        f"expected {tuple(shp)}. {fix}"
                    )
        if layers[-1]["type"] != "classifier" or int(layers[-1]["out"]) != self.n_reference:
            raise NRPInputError(
                f"'{where}': the last layer must be a classifier over {self.n_reference} reference vertices. {fix}"
            )


def expected_shapes(layers: list[dict]) -> list[dict[str, tuple]]:
    """Per layer, the parameter names and shapes its config implies."""
    out = []
    for L in layers:
        t = L.get("type")
        if t not in LAYER_TYPES:
            raise NRPInputError(f"unknown layer type {t!r}. Fix: retrain the model with this version of nrp.")
        if t in ("fc", "classifier"):
            s = {"W": (L["in"], L["out"]), "b": (L["out"],)}
        elif t == "ic":
            s = {"W": (L["n_rho"], L["n_theta"], L["in"], L["out"]), "b": (L["out"],)}
        else:
            c = L["width"]
            s = {"t": (c,), "W1": (2 * c, c), "b1": (c,), "W2": (c, c), "b2": (c,)}
        if t in ("fc", "ic") and L.get("bn"):
            names = ("bn_gamma", "bn_beta") if bn_mode(L) == "shape" else ("bn_gamma", "bn_beta", "bn_mean", "bn_var")
            s.update({k: (L["out"],) for k in names})
        out.append(s)
    return out


def bn_mode(layer: dict) -> str:
    """``"shape"`` (statistics of the shape's own vertices, the default) or ``"running"``."""
    mode = layer.get("bn_mode", "shape")
    if mode not in ("shape", "running"):
        raise NRPInputError(f"unknown batch-norm mode {mode!r}. Fix: retrain the model with this version of nrp.")
    return mode


def layer_widths(layers: list[dict]) -> list[tuple[int, int]]:
    """``(in, out)`` channels of every layer."""
    return [(L["width"], L["width"]) if L["type"] == "diffusion" else (L["in"], L["out"]) for L in layers]


def rotation_stack(W: np.ndarray) -> np.ndarray:
    """``W (R, T, cin, cout)`` -> ``(R * T * cin, T * cout)``: column block ``s`` is ``W[:, (t + s) mod T]``."""
    R, T, cin, cout = W.shape
    idx = (np.arange(T)[None, :] + np.arange(T)[:, None]) % T  # [s, t]
    Ws = W[:, idx]  # (R, T_s, T_t, cin, cout)
    return np.ascontiguousarray(Ws.transpose(0, 2, 3, 1, 4).reshape(R * T * cin, T * cout))


def spectral_diffusion(
    x: np.ndarray,
    evals: np.ndarray,
    evecs: np.ndarray,
    mass: np.ndarray,
    t: np.ndarray,
    *,
    evecs_mass_t: np.ndarray | None = None,
) -> np.ndarray:
    """Heat diffusion of each channel for its own time: ``(n, c)`` -> ``(n, c)`` (dtype of ``x``).

    ``evecs_mass_t``: ``(k, n)`` C-contiguous ``(mass[:, None] * evecs).T``, precomputed once
    per shape by :func:`forward_numpy` (``evecs`` then best C-contiguous too). Spectral
    coefficients below 1e-30 (after the decay ``exp(-lam t)``) are set to zero: they are
    otherwise float32 subnormals, which make the next matrix product much slower.
    """
    coef = evecs.T @ (mass[:, None] * x) if evecs_mass_t is None else evecs_mass_t @ x  # (k, c)
    coef = coef * np.exp(-evals[:, None] * np.abs(t)[None, :]).astype(x.dtype, copy=False)
    coef[np.abs(coef) < 1e-30] = 0.0
    return (evecs @ coef).astype(x.dtype, copy=False)


def forward_numpy(
    model: LearnedModel, feats: dict[str, np.ndarray], patch: sp.spmatrix | None = None, dtype=np.float32
) -> np.ndarray:
    """Logits ``(n, n_reference)`` of every vertex (inference mode: no dropout), in ``dtype`` (float32 default).

    ``feats``: :func:`~nrp_core.learn.features.shape_features` arrays (``x`` (n, in),
    ``evals``, ``evecs``, ``mass``); ``patch``: the ``(n * R * T, n)`` patch operator when the
    model has ``ic`` layers. For the top-k only, :func:`forward_topk` is faster (no
    ``(n, n_reference)`` array).
    """
    h, W, b = _trunk(model, feats, patch, dtype)
    return (h @ W + b).astype(dtype, copy=False)


def forward_topk(
    model: LearnedModel, feats: dict[str, np.ndarray], patch: sp.spmatrix | None = None, k: int = 5, *, block: int = 256
) -> tuple[np.ndarray, np.ndarray]:
    """``(topk_index (n, k) int64, topk_prob (n, k) float32)`` of the float32 forward pass, best first.

    The same numbers as ``softmax_topk(forward_numpy(...), k)``, with the classifier, the
    top-k and the log-sum-exp fused over blocks of ``block`` rows, so the ``(n, n_reference)``
    logits never exist at once (each block stays in cache).
    """
    h, W, b = _trunk(model, feats, patch, np.float32)
    n, m = h.shape[0], W.shape[1]
    k = int(max(1, min(k, m)))
    idx = np.empty((n, k), dtype=np.int64)
    prob = np.empty((n, k), dtype=np.float32)
    for s0 in range(0, n, int(block)):
        z = h[s0 : s0 + block] @ W
        z += b
        idx[s0 : s0 + block], prob[s0 : s0 + block] = _topk_inplace(z, k)
    return idx, prob


def _trunk(
    model: LearnedModel, feats: dict[str, np.ndarray], patch, dtype
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All layers but the classifier: ``(hidden (n, c), W (c, n_reference), b (n_reference,))`` in ``dtype``."""
    x = np.asarray(feats["x"], dtype=dtype)
    if x.ndim != 2 or x.shape[1] != model.n_inputs:
        raise NRPInputError(
            f"the features have {x.shape[-1] if x.ndim else 0} channels but the model expects "
            f"{model.n_inputs}. Fix: compute them with the model's feature spec "
            f"({model.config.get('features')}), as 'nrp predict' does."
        )
    n = x.shape[0]
    prm = model.params if dtype == np.float32 else {k: v.astype(dtype) for k, v in model.params.items()}
    model = LearnedModel(model.config, prm)
    if patch is not None:
        patch = patch.astype(dtype)
    ev, evec, mass = (np.asarray(feats[k], dtype=dtype) if k in feats else None for k in ("evals", "evecs", "mass"))
    evec_mt = None
    if any(L["type"] == "diffusion" for L in model.layers):  # the spectral operators, once per shape
        evec = np.ascontiguousarray(evec)
        evec_mt = np.ascontiguousarray((evec * mass[:, None]).T)
    last = len(model.layers) - 1
    for i, L in enumerate(model.layers):
        t = L["type"]
        if t == "classifier":
            if i != last:
                raise NRPInputError(
                    "the classifier must be the last layer. Fix: retrain the model with this version of nrp."
                )
            break
        if t == "fc":
            x = x @ model.p(i, "W") + model.p(i, "b")
        elif t == "ic":
            if patch is None:
                raise NRPInputError(
                    "the model has intrinsic-convolution layers but no patch operator was given. "
                    "Fix: build it with nrp_core.learn.patches.patch_operator (nrp predict does)."
                )
            W = model.p(i, "W")
            R, T = W.shape[:2]
            X = np.asarray(patch @ x, dtype=dtype).reshape(n, R * T * x.shape[1])
            y = (X @ rotation_stack(W)).reshape(n, T, W.shape[3])
            x = y.max(axis=1) + model.p(i, "b")
        else:
            d = spectral_diffusion(x, ev, evec, mass, model.p(i, "t"), evecs_mass_t=evec_mt)
            h = np.maximum(np.concatenate([x, d], axis=1) @ model.p(i, "W1") + model.p(i, "b1"), 0.0)
            x = x + h @ model.p(i, "W2") + model.p(i, "b2")
        if t in ("fc", "ic"):
            if L.get("bn"):
                if bn_mode(L) == "shape":
                    mu = x.mean(axis=0)
                    var = np.square(x - mu).mean(axis=0)
                else:
                    mu, var = model.p(i, "bn_mean"), model.p(i, "bn_var")
                scale = (model.p(i, "bn_gamma") / np.sqrt(var + BN_EPS)).astype(dtype)
                x = (x - mu.astype(dtype)) * scale + model.p(i, "bn_beta")
            if L.get("relu", True):
                x = np.maximum(x, 0.0)
        x = x.astype(dtype, copy=False)
    return x, model.p(last, "W"), model.p(last, "b")


def _topk_inplace(z: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Top-``k`` indices and softmax probabilities of the rows of float32 ``z`` (overwritten)."""
    n = z.shape[0]
    r = np.arange(n)
    idx = np.empty((n, k), dtype=np.int64)
    top = np.empty((n, k), dtype=np.float32)
    for j in range(k):
        a = np.argmax(z, axis=1)
        idx[:, j], top[:, j] = a, z[r, a]
        z[r, a] = -np.inf
    z[r[:, None], idx] = top  # restore
    mx = top[:, :1]
    z -= mx
    np.exp(z, out=z)
    lse = np.log(z.sum(axis=1, dtype=np.float64)).astype(np.float32)[:, None] + mx
    return idx, np.exp(top - lse).astype(np.float32)


def softmax_topk(logits: np.ndarray, k: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """``(topk_index (n, k) int64, topk_prob (n, k) float32)``, best first, probabilities of the full softmax.

    ``k`` row-wise argmax passes (cheaper than a partition for small ``k``) and one float32
    log-sum-exp; ``logits`` is left unchanged.
    """
    z = np.array(logits, dtype=np.float32)
    k = int(max(1, min(k, z.shape[1])))
    return _topk_inplace(z, k)

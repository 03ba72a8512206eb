"""The :class:`Map`: a dense vertex map in the ``.npz`` map-file contract.

Keys (see docs/contracts.md): ``map`` int64 (n_source,), target vertex or -1;
``confidence`` float32 (n_source,) in [0, 1], 0 where ``map`` is -1; optional
``topk_index`` int64 (n_source, k) and ``topk_prob`` float32 (n_source, k); ``source``
and ``target`` str; ``meta`` str (JSON). Always in the user's original vertex indices.
Files are written atomically and read with ``allow_pickle=False``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from nrp_core.errors import NRPInputError
from nrp_core.fileio import save_npz_deterministic
from nrp_core.input_files import check_input_file
from nrp_core.mesh.neighbourhoods import adjacency, triangle_edges

_KEYS = {"map", "confidence", "source", "target", "meta", "topk_index", "topk_prob"}


@dataclass
class Map:
    target: np.ndarray
    confidence: np.ndarray
    source_name: str = ""
    target_name: str = ""
    meta: dict[str, Any] = field(default_factory=dict)
    topk_index: np.ndarray | None = None
    topk_prob: np.ndarray | None = None
    extras: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.target = np.asarray(self.target, dtype=np.int64).reshape(-1)
        conf = np.clip(np.nan_to_num(np.asarray(self.confidence, dtype=np.float32).reshape(-1)), 0.0, 1.0)
        if conf.shape != self.target.shape:
            raise ValueError(f"confidence has shape {conf.shape}, map has {self.target.shape}")
        conf[self.target < 0] = 0.0
        self.confidence = conf
        if (self.topk_index is None) != (self.topk_prob is None):
            raise ValueError("topk_index and topk_prob go together")
        if self.topk_index is not None:
            self.topk_index = np.asarray(self.topk_index, dtype=np.int64)
            self.topk_prob = np.asarray(self.topk_prob, dtype=np.float32)

    @property
    def n_source(self) -> int:
        return int(self.target.shape[0])

    @property
    def matched_fraction(self) -> float:
        return float((self.target >= 0).mean()) if self.n_source else 0.0

    @property
    def mean_confidence(self) -> float:
        ok = self.target >= 0
        return float(self.confidence[ok].mean()) if ok.any() else 0.0

    def save(self, path: str | os.PathLike) -> None:
        """Write the map file atomically."""
        arrays: dict[str, np.ndarray] = {
            "map": self.target,
            "confidence": self.confidence,
            "source": np.array(str(self.source_name)),
            "target": np.array(str(self.target_name)),
            "meta": np.array(json.dumps(self.meta, default=str)),
        }
        if self.topk_index is not None:
            arrays["topk_index"] = self.topk_index
            arrays["topk_prob"] = self.topk_prob
        for key, val in (self.extras or {}).items():
            if key in arrays:
                raise ValueError(f"extras key '{key}' clashes with a map-file key")
            arrays[key] = np.asarray(val)
        save_npz_deterministic(path, arrays)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Map":
        """Read a map file; a corrupt or foreign file is one clear :class:`NRPInputError`."""
        p = check_input_file(path, "map")
        try:
            with np.load(p, allow_pickle=False) as z:
                files = set(z.files)
                missing = {"map", "confidence"} - files
                if missing:
                    raise NRPInputError(
                        f"'{p}' is not an nrp map file: missing {sorted(missing)}. Fix: pass a file written by 'nrp match'."
                    )
                target = np.array(z["map"])
                conf = np.array(z["confidence"])
                meta = json.loads(str(z["meta"])) if "meta" in files else {}
                topk_i = np.array(z["topk_index"]) if "topk_index" in files else None
                topk_p = np.array(z["topk_prob"]) if "topk_prob" in files else None
                src = str(z["source"]) if "source" in files else ""
                tgt = str(z["target"]) if "target" in files else ""
                extras = {k: np.array(z[k]) for k in files - _KEYS}
        except NRPInputError:
            raise
        except Exception as exc:
            raise NRPInputError(
                f"cannot read map '{p}': the file is corrupt ({type(exc).__name__}: {exc}). Fix: write it again with 'nrp match'."
            ) from None
        target, conf, topk_i, topk_p = validate_map_arrays(p, target, conf, topk_i, topk_p)
        return cls(target, conf, src, tgt, meta, topk_i, topk_p, extras)


_REWRITE = "Fix: write the map again with 'nrp match' (or 'nrp predict')."
_PROB_TOL = 1e-5  # float32 round-off allowed outside [0, 1]


def _is_real(a: np.ndarray) -> bool:
    """Whether ``a`` holds real numbers (integer or floating; not bool, complex, str, object)."""
    return np.issubdtype(a.dtype, np.integer) or np.issubdtype(a.dtype, np.floating)


def _check_probabilities(p: Path, key: str, a: np.ndarray) -> None:
    """``a`` must be real, finite and in [0, 1] (to float32 round-off)."""
    if not _is_real(a):
        raise NRPInputError(f"'{p}': '{key}' must hold numbers, found {a.dtype}. {_REWRITE}")
    bad = ~np.isfinite(a)
    if bad.any():
        raise NRPInputError(f"'{p}': '{key}' holds {int(bad.sum())} non-finite value(s) (NaN or inf). {_REWRITE}")
    if a.size and (a.min() < -_PROB_TOL or a.max() > 1 + _PROB_TOL):
        raise NRPInputError(
            f"'{p}': '{key}' must lie in [0, 1], found {float(a.min()):g} to {float(a.max()):g}. {_REWRITE}"
        )


def validate_map_arrays(
    p: Path, target: np.ndarray, conf: np.ndarray, topk_i: np.ndarray | None, topk_p: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Check the arrays of map file ``p`` against the contract (docs/contracts.md).

    ``target`` (n,) integer >= -1; ``confidence`` (n,) real, finite, in [0, 1];
    ``topk_index`` (n, k) integer >= -1 and ``topk_prob`` (n, k) real, finite, in [0, 1],
    both or neither. Returns ``(target int64, confidence float32 clipped to [0, 1],
    topk_index int64 | None, topk_prob float32 | None)``; any breach is one
    :class:`NRPInputError` naming the key, the problem and the fix. Indices are checked
    against the meshes later (:func:`map_to_internal`), where their sizes are known.
    """
    if target.ndim != 1 or not np.issubdtype(target.dtype, np.integer):
        raise NRPInputError(
            f"'{p}': 'map' must be a 1-D integer array, found {target.dtype} {target.shape}. {_REWRITE}"
        )
    target = target.astype(np.int64)
    if target.size and target.min() < -1:
        raise NRPInputError(
            f"'{p}': 'map' holds {int((target < -1).sum())} value(s) below -1 (smallest {int(target.min())}); "
            f"-1 is the only 'no counterpart' value. {_REWRITE}"
        )
    if conf.shape != target.shape:
        raise NRPInputError(
            f"'{p}': 'confidence' has shape {conf.shape} but 'map' has {target.shape}; they must match. {_REWRITE}"
        )
    _check_probabilities(p, "confidence", conf)
    conf = np.clip(conf.astype(np.float32), 0.0, 1.0)
    if (topk_i is None) != (topk_p is None):
        have, miss = ("topk_index", "topk_prob") if topk_p is None else ("topk_prob", "topk_index")
        raise NRPInputError(f"'{p}': '{have}' is present without '{miss}'; the two go together. {_REWRITE}")
    if topk_i is not None:
        if (
            topk_i.ndim != 2
            or topk_i.shape[0] != target.shape[0]
            or topk_i.shape[1] < 1
            or not np.issubdtype(topk_i.dtype, np.integer)
        ):
            raise NRPInputError(
                f"'{p}': 'topk_index' must be an integer array of shape ({target.shape[0]}, k), found "
                f"{topk_i.dtype} {topk_i.shape}. {_REWRITE}"
            )
        if topk_p.shape != topk_i.shape:
            raise NRPInputError(
                f"'{p}': 'topk_prob' has shape {topk_p.shape} but 'topk_index' has {topk_i.shape}; "
                f"they must match. {_REWRITE}"
            )
        if topk_i.min() < -1:
            raise NRPInputError(f"'{p}': 'topk_index' holds values below -1 (smallest {int(topk_i.min())}). {_REWRITE}")
        _check_probabilities(p, "topk_prob", topk_p)
        topk_i, topk_p = topk_i.astype(np.int64), np.clip(topk_p.astype(np.float32), 0.0, 1.0)
    return target, conf, topk_i, topk_p


def map_to_internal(vertex_map: "Map | np.ndarray", from_shape, to_shape, fix: str) -> np.ndarray:
    """A map over ``from_shape``'s original vertices as internal indices.

    ``vertex_map``: a :class:`Map` or ``(from_shape.n_original,) int64`` original vertex of
    ``to_shape`` per original vertex of ``from_shape`` (-1 none). Returns
    ``(from_shape.n_vertices,) int64`` internal ``to_shape`` vertex per internal
    ``from_shape`` vertex (-1 none). ``fix`` completes the message when the size is wrong
    (it names the expected direction of the map).
    """
    t = vertex_map.target if isinstance(vertex_map, Map) else np.asarray(vertex_map, dtype=np.int64).reshape(-1)
    if t.shape != (from_shape.n_original,):
        raise NRPInputError(
            f"the map has {t.size} entries but '{from_shape.name}' has {from_shape.n_original} vertices. Fix: {fix}"
        )
    if t.max(initial=-1) >= to_shape.n_original:
        raise NRPInputError(
            f"the map points to vertex {int(t.max())} but '{to_shape.name}' has {to_shape.n_original}. "
            "Fix: the map belongs to another mesh (or its direction is reversed)."
        )
    if t.min(initial=0) < -1:
        raise NRPInputError(
            f"the map holds values below -1 (smallest {int(t.min())}). "
            "Fix: -1 is the only 'no counterpart' value; write the map again with 'nrp match'."
        )
    topk = vertex_map.topk_index if isinstance(vertex_map, Map) else None
    if topk is not None and topk.max(initial=-1) >= to_shape.n_original:
        raise NRPInputError(
            f"the map's 'topk_index' points to vertex {int(topk.max())} but '{to_shape.name}' has "
            f"{to_shape.n_original}. Fix: the map belongs to another mesh (or its direction is reversed)."
        )
    o = t[from_shape.internal_to_original]
    return np.where(o >= 0, to_shape.original_to_internal[np.maximum(o, 0)], -1)


def fill_inverse_holes(
    inverse: np.ndarray,
    confidence: np.ndarray,
    triangles: np.ndarray,
    allowed: np.ndarray | None = None,
    passes: int = 3,
) -> tuple[np.ndarray, np.ndarray]:
    """Close the holes an inverted vertex map leaves between the vertices it hits.

    A dense map onto a mesh hits only some of its vertices (several sources land on one
    vertex, others on none), so ``inverse`` from :func:`inverse_vertex_map` is -1 on scattered
    vertices inside matched regions. A vertex at -1 of which more than half the neighbours
    (edges of ``triangles (m, 3)``) have a partner takes the partner and confidence of its most
    confident such neighbour; ``passes`` rounds close holes up to that many vertices across.
    The rule fills holes, not borders: a vertex just outside a matched region has at most
    half its neighbours matched, so a partial match does not grow. ``allowed (n,) bool``:
    only those vertices may be filled. Returns new ``(inverse (n,) int64, confidence (n,))``.
    """
    inverse = np.asarray(inverse, dtype=np.int64).copy()
    confidence = np.asarray(confidence).copy()
    n = inverse.shape[0]
    F = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    if n == 0 or F.shape[0] == 0:
        return inverse, confidence
    A = adjacency(triangle_edges(F, n), n)
    degree = np.asarray(A.sum(axis=1)).ravel()
    may = np.ones(n, bool) if allowed is None else np.asarray(allowed, bool)
    for _ in range(int(passes)):
        hit = inverse >= 0
        matched_neighbours = A @ hit.astype(np.float64)
        fill = np.flatnonzero(~hit & may & (2 * matched_neighbours > degree))
        if fill.size == 0:
            break
        # the most confident matched neighbour (confidence + 1, so a zero-confidence partner still counts)
        W = A[fill].multiply((confidence + 1.0) * hit).tocsr()
        best = np.asarray(W.argmax(axis=1)).ravel()
        inverse[fill] = inverse[best]
        confidence[fill] = confidence[best]
    return inverse, confidence


def inverse_vertex_map(T: np.ndarray, confidence: np.ndarray, n_target: int) -> tuple[np.ndarray, np.ndarray]:
    """Invert a vertex map ``T (n_source,) int64`` (-1 none): for each of the ``n_target``
    target vertices, the most confident source vertex mapped to it (-1 none), and that
    confidence. Returns ``(inverse (n_target,) int64, confidence (n_target,) float64)``."""
    inv = np.full(n_target, -1, dtype=np.int64)
    conf = np.zeros(n_target)
    ok = np.flatnonzero(T >= 0)
    if ok.size:
        order = ok[np.lexsort((confidence[ok], T[ok]))]  # by target vertex, then confidence ascending
        inv[T[order]] = order  # the most confident source vertex writes last
        conf[T[order]] = confidence[order]
    return inv, conf

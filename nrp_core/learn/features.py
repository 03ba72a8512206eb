"""Per-shape network inputs, cached on disk: SHOT + WKS descriptors and a unit-area eigenbasis.

All arrays refer to the shape's *internal* vertices. The eigenbasis is rescaled to unit
area (``evals * area``, ``evecs * sqrt(area)``, ``mass / area``) so that learned diffusion
times do not depend on the model units. Entries are keyed by the geometry and the
:class:`FeatureSpec` in a :class:`nrp_core.cache.DiskCache` (kind ``learn_features``).
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass

import numpy as np

from nrp_core.cache import DiskCache, as_disk_cache, content_key
from nrp_core.descriptors.shot import shot
from nrp_core.descriptors.wks import wks
from nrp_core.errors import NRPInputError
from nrp_core.mesh.shape import Shape
from nrp_core.spectral.eigen import eigenbasis

FEATURE_VERSION = 1


@dataclass(frozen=True)
class FeatureSpec:
    """What the network sees per vertex.

    ``shot_radius``: SHOT support in units of sqrt(area) (0 = no SHOT block, 352 dims
    otherwise); ``n_wks``: WKS energies (0 = none); ``n_eig``: eigenpairs for WKS and the
    diffusion layers.
    """

    shot_radius: float = 0.07
    n_wks: int = 64
    n_eig: int = 128

    @property
    def n_inputs(self) -> int:
        return (352 if self.shot_radius > 0 else 0) + int(self.n_wks)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "FeatureSpec":
        return cls(float(d["shot_radius"]), int(d["n_wks"]), int(d["n_eig"]))


def _compute(shape: Shape, spec: FeatureSpec) -> dict[str, np.ndarray]:
    basis = eigenbasis(shape, spec.n_eig, cache=False)
    blocks = []
    if spec.shot_radius > 0:
        blocks.append(shot(shape, radius=spec.shot_radius))
    if spec.n_wks > 0:
        w = wks(basis, spec.n_wks)
        # per-energy scale of a unit-area shape (WKS of a unit-area shape is ~1 on average)
        blocks.append(w / np.maximum(w.mean(axis=0, keepdims=True), 1e-12))
    x = np.concatenate(blocks, axis=1) if blocks else np.zeros((shape.n_vertices, 0))
    area = basis.area
    return {
        "x": x.astype(np.float32),
        "evals": (basis.evals * area).astype(np.float32),
        "evecs": (basis.evecs * np.sqrt(area)).astype(np.float32),
        "mass": (basis.mass / area).astype(np.float32),
    }


def shape_features(
    shape: Shape, spec: FeatureSpec = FeatureSpec(), *, cache: DiskCache | str | os.PathLike | bool | None = None
) -> dict[str, np.ndarray]:
    """Network inputs of ``shape`` (memoised on the shape, cached on disk).

    Returns ``x`` (n, spec.n_inputs) float32, ``evals`` (k,) float32 (unit-area
    eigenvalues), ``evecs`` (n, k) float32 (unit-area M-orthonormal), ``mass`` (n,)
    float32 (vertex areas / total area, sums to 1). ``k = min(spec.n_eig, n)``.
    """
    if shape.is_point_cloud:
        raise NRPInputError(
            f"'{shape.name}' is a point cloud (no faces); the learned matcher needs a triangle "
            "surface (SHOT normals, Laplacian). Fix: reconstruct a surface first (e.g. Poisson "
            "reconstruction in MeshLab or Blender) and pass the mesh."
        )
    memo_key = f"learn_features:{sorted(spec.to_dict().items())}"
    if memo_key in shape._memo:
        return shape._memo[memo_key]
    store = as_disk_cache(cache)
    key = content_key(
        "learn_features",
        {"vertices": shape.vertices, "faces": shape.faces},
        {**spec.to_dict(), "version": FEATURE_VERSION},
    )
    arrays, _ = store.get_or_compute(
        "learn_features", key, lambda: _compute(shape, spec), ("x", "evals", "evecs", "mass")
    )
    if arrays["x"].shape != (shape.n_vertices, spec.n_inputs):  # foreign entry
        arrays = _compute(shape, spec)
        store.store("learn_features", key, arrays)
    shape._memo[memo_key] = arrays
    return arrays

"""Per-target-vertex part labels of a scene: which found part claims each vertex, and its query vertex."""

from __future__ import annotations

import numpy as np

from nrp_core.mesh.shape import Shape
from nrp_core.parts.scene import Scene


def vertex_offsets(meshes: list[Shape]) -> np.ndarray:
    """``(M+1,) int64``: where each mesh's ORIGINAL vertices start when the meshes are laid end to end."""
    return np.concatenate([[0], np.cumsum([m.n_original for m in meshes])]).astype(np.int64)


def target_labels(
    scene: Scene, parts_inverse: list[np.ndarray], query_original: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(offsets (M+1,), labels (N,), inverse (N,))`` over the ORIGINAL vertices of the scene's
    ``M`` meshes laid end to end (mesh ``m`` is ``offsets[m]:offsets[m+1]``), all int64.

    ``parts_inverse``: per part, best first, ``(n_scene,) int64`` the query internal vertex of
    each scene vertex in the part's region (-1 outside); ``query_original (n_q,) int64``: the
    query's original id of each internal vertex. ``labels`` is the index of the best part whose
    region holds the vertex (-1 none), ``inverse`` that part's query vertex (original id, -1).
    """
    offsets = vertex_offsets(scene.meshes)
    labels = np.full(int(offsets[-1]), -1, dtype=np.int64)
    inverse = np.full(int(offsets[-1]), -1, dtype=np.int64)
    for i in range(len(parts_inverse) - 1, -1, -1):  # worse parts first: the better part wins
        region = np.flatnonzero(parts_inverse[i] >= 0)
        mesh, orig = scene.to_original(region)
        ok = orig >= 0
        flat = offsets[mesh[ok]] + orig[ok]
        labels[flat] = i
        inverse[flat] = query_original[parts_inverse[i][region[ok]]]
    return offsets, labels, inverse

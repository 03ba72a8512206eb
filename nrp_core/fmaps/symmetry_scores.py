"""Intrinsic scores that tell a correct full map from a (partly) left/right-flipped one.

Symmetric flips are the dominant failure of axiomatic full matching: the descriptors (WKS)
are symmetric, so the map and its mirror have the same descriptor energy. A fully flipped
map reverses orientation everywhere; a *partly* flipped one (say the upper body mirrored,
the legs not) folds somewhere, maps two regions onto one (low coverage) and reverses
orientation locally. The scores below measure those three effects on a pointwise map
``T (n1,) int64`` (source vertex -> target vertex, internal indices), all scale-free:

- :func:`local_chirality`: per-face orientation agreement of a band-limited image of the
  source in the target, its area-weighted mean and the area fraction that is reversed;
- :func:`coverage`: the target area fraction hit by the map (a flip of a part maps the
  part and its mirror onto one side, so coverage drops);
- :func:`map_score`: one number, higher is better, that combines them.
"""

from __future__ import annotations

import numpy as np


def face_normals_areas(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unnormalised face normals ``(m, 3)`` (length = 2 x area) and areas ``(m,)`` of a mesh."""
    v0 = vertices[faces[:, 0]]
    n = np.cross(vertices[faces[:, 1]] - v0, vertices[faces[:, 2]] - v0)
    return n, 0.5 * np.linalg.norm(n, axis=1)


def outward_faces(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``faces (m, 3)`` reordered, if needed, so that normals point away from the centroid on average."""
    n, _ = face_normals_areas(vertices, faces)
    centres = vertices[faces].mean(axis=1) - vertices.mean(axis=0)
    return faces if float(np.einsum("ij,ij->", centres, n)) >= 0 else faces[:, ::-1].copy()


def smooth_image(
    T: np.ndarray,
    evecs1: np.ndarray,
    evecs2: np.ndarray,
    mass1: np.ndarray,
    mass2: np.ndarray,
    vertices2: np.ndarray,
    k: int = 30,
) -> np.ndarray:
    """``(n1, 3)`` band-limited image of the source in target coordinates through ``T``.

    The target coordinates ``vertices2 (n2, 3)`` are projected on ``k`` target basis
    functions (``evecs2 (n2, >=k)``, M-orthonormal for ``mass2 (n2,)``) and pulled back
    with the functional map of ``T`` (``evecs1 (n1, >=k)``, ``mass1 (n1,)``): a smooth
    surface shaped like the target and parametrised like the source.
    """
    k = min(k, evecs1.shape[1], evecs2.shape[1])
    P1, P2 = evecs1[:, :k], evecs2[:, :k]
    C = P1.T @ (mass1[:, None] * P2[T])  # (k, k) pull-back
    coords = P2.T @ (mass2[:, None] * vertices2)  # (k, 3)
    return P1 @ (C @ coords)


def local_chirality(
    T: np.ndarray, faces1: np.ndarray, image1: np.ndarray, normals2: np.ndarray, face_areas1: np.ndarray
) -> tuple[float, float, np.ndarray]:
    """Orientation agreement of ``T`` per source face.

    ``image1 (n1, 3)``: the source embedded in the target's space (:func:`smooth_image`);
    ``normals2 (n2, 3)``: outward unit target vertex normals; ``face_areas1 (m1,)``.
    Each source face's normal in the image is compared with the target normals at the
    matched vertices: ``s_f = cos`` of the angle, in [-1, 1]. Returns ``(mean, reversed,
    s (m1,))``: the area-weighted mean of ``s`` (+1 keeps orientation, -1 mirrors) and the
    area fraction where ``s < 0``. The source faces must be outward-oriented.
    """
    f = faces1
    cr = np.cross(image1[f[:, 1]] - image1[f[:, 0]], image1[f[:, 2]] - image1[f[:, 0]])
    nn = normals2[T[f]].sum(axis=1)
    den = np.linalg.norm(cr, axis=1) * np.linalg.norm(nn, axis=1)
    s = np.einsum("ij,ij->i", cr, nn) / np.maximum(den, 1e-300)
    s[den <= 1e-300] = 0.0
    w = face_areas1 / max(float(face_areas1.sum()), 1e-300)
    return float(w @ s), float(w @ (s < 0)), s


def coverage(T: np.ndarray, mass2: np.ndarray) -> float:
    """Fraction ``[0, 1]`` of the target area (lumped ``mass2 (n2,)``) hit by ``T (n1,)``."""
    hit = np.zeros(mass2.shape[0], dtype=bool)
    hit[T] = True
    return float(mass2[hit].sum() / max(float(mass2.sum()), 1e-300))


def map_score(chirality: float, reversed_fraction: float, cover: float) -> float:
    """One score, higher is better: orientation kept everywhere and the target covered.

    ``chirality - 2 * reversed_fraction + cover``; a correct map scores about 2, a fully
    flipped one about -2, a partly flipped one in between (its reversed part counts twice).
    """
    return float(chirality - 2.0 * reversed_fraction + cover)

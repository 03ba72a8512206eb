"""Orientation of a pointwise map: outward vertex normals and the global chirality score.

A left/right flip reverses orientation; :func:`chirality_score` measures it on the smooth
image of the source under the band-limited map (+1 keeps orientation, -1 mirrors).
"""

from __future__ import annotations

import numpy as np

from nrp_core.fmaps.conversions import p2p_to_fm
from nrp_core.fmaps.spectral_shape import SpectralShape
from nrp_core.mesh.shape import area_weighted_vertex_normals


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``(n, 3)`` area-weighted vertex normals, oriented outward w.r.t. the centroid on average."""
    v0, v1, v2 = (vertices[faces[:, i]] for i in range(3))
    fn = np.cross(v1 - v0, v2 - v0)
    inward = np.sum(np.einsum("ij,ij->i", (v0 + v1 + v2) / 3 - vertices.mean(0), fn)) < 0
    vn = area_weighted_vertex_normals(vertices, faces)
    return -vn if inward else vn


def chirality_score(
    T: np.ndarray,
    sp1: SpectralShape,
    sp2: SpectralShape,
    faces1: np.ndarray,
    normals2: np.ndarray,
    k: int = 20,
    k2: int | None = None,
) -> float:
    """Orientation agreement in [-1, 1] of the pointwise map ``T (n1,)``: +1 keeps, -1 mirrors.

    The target coordinates are pulled back through the band-limited map (``k`` basis
    functions), which gives a smooth image of the source; each source triangle's normal in
    that image is compared with the target's outward normals ``normals2 (n2, 3)`` at the
    matched vertices. Left/right flips are orientation-reversing, so they score near -1.
    Area weighted.
    """
    k2 = min(k if k2 is None else k2, sp2.evecs.shape[1])
    k = min(k, sp1.evecs.shape[1])
    C = p2p_to_fm(T, sp1.evecs[:, :k], sp2.evecs[:, :k2], sp1.mass)
    coords = sp2.evecs[:, :k2].T @ (sp2.mass[:, None] * sp2.vertices)  # (k2, 3)
    F = sp1.evecs[:, :k] @ (C @ coords)  # (n1, 3) smooth image
    f = faces1
    cr = np.cross(F[f[:, 1]] - F[f[:, 0]], F[f[:, 2]] - F[f[:, 0]])
    nn = normals2[T[f]].sum(axis=1)
    # source faces are oriented outward (vertex_normals convention) when sp1 is
    v1n = vertex_normals(sp1.vertices, f)
    s1 = np.sign(
        np.sum(
            np.einsum(
                "ij,ij->i",
                np.cross(sp1.vertices[f[:, 1]] - sp1.vertices[f[:, 0]], sp1.vertices[f[:, 2]] - sp1.vertices[f[:, 0]]),
                v1n[f].sum(1),
            )
        )
    )
    den = np.sum(np.linalg.norm(cr, axis=1) * np.linalg.norm(nn, axis=1))
    return float(s1 * np.sum(np.einsum("ij,ij->i", cr, nn)) / max(den, 1e-300))

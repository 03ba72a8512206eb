"""Vertex-to-vertex maps refined to surface points (a face and barycentric coordinates).

Given a map TARGET -> SOURCE (one source vertex per target vertex), each target vertex
is moved off the source's vertices onto the source surface: the map induces a
functional map C = Phi_T^T M_T Phi_S[T] (k x k), each target vertex gets the smooth
spectral position ``Phi_T[i] C`` in the source's eigenbasis, and that position is
projected onto the source triangles around its matched vertex (faces of the 1-ring
of T[i]) in the k-dimensional embedding. Fields interpolated at those surface points
are smooth wherever the map is, instead of piecewise constant.

Above :data:`SPECTRAL_UP_TO_VERTICES` vertices (either mesh) the eigenbases would cost more
than the whole proxied match and memory in proportion to the mesh, so the ``auto``
embedding is ``positions``: each target vertex's smooth position is the mean of the 3-D
source positions its target 1-ring is matched to, projected the same way onto the source
triangles around T[i] in 3-D. Candidates are searched in chunks of target vertices, so the
memory is a few vectors per vertex.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from nrp_core.mesh.closest_point import closest_point_barycentric
from nrp_core.mesh.neighbourhoods import adjacency, vertex_faces
from nrp_core.mesh.rows import unique_id_rows
from nrp_core.mesh.shape import Shape
from nrp_core.progress import tick
from nrp_core.spectral import eigenbasis

SPECTRAL_UP_TO_VERTICES = 64_000  # the proxied match's threshold (nrp_core.fmaps.multires)
CANDIDATE_CHUNK = 50_000  # target vertices whose candidate faces are compared at once


@dataclass(frozen=True)
class SurfacePoints:
    """Points on the SOURCE surface, one per TARGET internal vertex.

    ``face`` ``(n_t,) int64`` source face (-1 where the target vertex has no counterpart);
    ``bary`` ``(n_t, 3) float64`` barycentric weights of that face's corners (rows sum to 1).
    """

    face: np.ndarray
    bary: np.ndarray

    @property
    def valid(self) -> np.ndarray:
        return self.face >= 0

    def interpolate(self, source_faces: np.ndarray, values: np.ndarray) -> np.ndarray:
        """Per-source-vertex ``values`` ``(n_s, d)`` at the points: ``(n_t, d)``, NaN where invalid."""
        values = np.asarray(values, dtype=np.float64)
        flat = values.reshape(len(values), -1)
        out = np.full((len(self.face), flat.shape[1]), np.nan)
        ok = self.valid
        corners = source_faces[self.face[ok]]  # (k, 3)
        out[ok] = np.einsum("kj,kjd->kd", self.bary[ok], flat[corners])
        return out.reshape((len(self.face),) + values.shape[1:])

    def positions(self, source: Shape) -> np.ndarray:
        """``(n_t, 3)`` 3-D source positions of the points (NaN where invalid)."""
        return self.interpolate(source.faces, source.vertices)


def refine_to_surface_points(
    source: Shape, target: Shape, T: np.ndarray, *, k: int = 40, embedding: str = "spectral"
) -> SurfacePoints:
    """Surface points on ``source`` for a vertex map ``T`` TARGET -> SOURCE.

    ``T``: ``(n_target_internal,) int64`` source internal vertex per target internal
    vertex, -1 none. ``embedding``: ``spectral`` (smoothed functional-map embedding of ``k``
    eigenfunctions), ``positions`` (smoothed 3-D positions, for large meshes), ``auto``
    (``spectral`` up to :data:`SPECTRAL_UP_TO_VERTICES` vertices, else ``positions``) or
    ``vertex`` (no refinement: the matched vertex itself).
    Returns :class:`SurfacePoints` with one point per target internal vertex.
    """
    source.require_faces("surface-point transfer")
    T = np.asarray(T, dtype=np.int64)
    ok = T >= 0
    n_t = target.n_vertices
    VF = vertex_faces(source.faces, source.n_vertices)
    if embedding == "auto":
        large = max(source.n_vertices, target.n_vertices) > SPECTRAL_UP_TO_VERTICES
        embedding = "positions" if large else "spectral"
    if embedding == "vertex" or not ok.any():
        face = np.full(n_t, -1, dtype=np.int64)
        bary = np.zeros((n_t, 3))
        first_face = np.asarray(VF.argmax(axis=1)).ravel()
        face[ok] = first_face[T[ok]]
        corner = np.argmax(source.faces[face[ok]] == T[ok][:, None], axis=1)
        bary[np.flatnonzero(ok), corner] = 1.0
        return SurfacePoints(face, bary)
    if embedding == "spectral":
        k_eff = int(min(k, source.n_vertices - 2, target.n_vertices - 2))
        es, et = eigenbasis(source, k_eff), eigenbasis(target, k_eff)
        phi_s, phi_t = es.evecs[:, :k_eff], et.evecs[:, :k_eff]
        C = phi_t[ok].T @ (et.mass[ok, None] * phi_s[T[ok]])  # (k, k): source coefficients -> target
        emb = phi_t @ C  # (n_t, k) smooth image of each target vertex in source spectral coordinates
    elif embedding == "positions":
        phi_s = np.asarray(source.vertices, dtype=np.float64)
        emb = _smoothed_images(target, T, phi_s)
    else:
        raise ValueError(f"unknown embedding {embedding!r}")
    ring = adjacency(source.edges, source.n_vertices) + sp.identity(source.n_vertices, format="csr")
    face = np.full(n_t, -1, dtype=np.int64)
    out_b = np.zeros((n_t, 3))
    rows_ok = np.flatnonzero(ok)
    for start in range(0, len(rows_ok), CANDIDATE_CHUNK):
        rows_t = rows_ok[start : start + CANDIDATE_CHUNK]
        f, b = _closest_candidates(source, ring, VF, phi_s, T[rows_t], emb[rows_t])
        face[rows_t], out_b[rows_t] = f, b
        tick(start / len(rows_ok), "surface points")
    return SurfacePoints(face, out_b)


def _smoothed_images(target: Shape, T: np.ndarray, coords: np.ndarray) -> np.ndarray:
    """``(n_t, d)``: per target vertex the mean of ``coords[T[j]]`` over its 1-ring and itself
    (matched vertices only; unmatched rows keep 0)."""
    ok = T >= 0
    A = adjacency(target.edges, target.n_vertices) + sp.identity(target.n_vertices, format="csr")
    A = (A @ sp.diags(ok.astype(np.float64))).tocsr()
    images = np.where(ok[:, None], coords[np.maximum(T, 0)], 0.0)
    count = np.asarray(A.sum(axis=1)).ravel()
    return (A @ images) / np.maximum(count, 1.0)[:, None]


def _closest_candidates(
    source: Shape, ring: sp.csr_matrix, VF: sp.csr_matrix, phi_s: np.ndarray, matched: np.ndarray, emb: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """For rows matched to source vertices ``matched (m,)`` with embedded positions ``emb (m, d)``:
    the source face of the 1-ring of each matched vertex whose triangle (in ``phi_s (n_s, d)``
    coordinates) is closest, ``(face (m,) int64, bary (m, 3))``."""
    sub = (ring[matched] @ VF).tocoo()  # faces touching the 1-ring of each matched vertex
    pt = sub.row.astype(np.int64)
    fc = sub.col.astype(np.int64)
    corners = source.faces[fc]
    bary = closest_point_barycentric(emb[pt], phi_s[corners[:, 0]], phi_s[corners[:, 1]], phi_s[corners[:, 2]])
    proj = np.einsum("kj,kjd->kd", bary, phi_s[corners])
    dist = np.sum((proj - emb[pt]) ** 2, axis=1)
    order = np.lexsort((dist, pt))
    first = np.ones(order.size, dtype=bool)
    first[1:] = pt[order][1:] != pt[order][:-1]
    best = order[first]
    face = np.full(len(matched), -1, dtype=np.int64)
    out = np.zeros((len(matched), 3))
    face[pt[best]] = fc[best]
    out[pt[best]] = bary[best]
    return face, out


def surface_points_from_corners(
    source: Shape, target: Shape, corners: np.ndarray, bary: np.ndarray
) -> tuple[SurfacePoints, np.ndarray]:
    """Surface points a matcher already found: ``(points, found)``.

    ``corners`` ``(n_target_original, 3) int64``: for each target user vertex the SOURCE user
    vertex ids of the triangle its image lies on (-1 none); ``bary`` ``(n_target_original, 3)``
    the weights of those corners. Returns :class:`SurfacePoints` per target internal vertex and
    ``found (n_target_internal,) bool``: where the triangle exists on ``source`` as given (a
    map made on another version of the mesh finds none and must be refined instead).
    """
    corners = np.asarray(corners, dtype=np.int64)[target.internal_to_original]
    bary = np.asarray(bary, dtype=np.float64)[target.internal_to_original]
    inner = source.original_to_internal_indices(corners)
    ok = np.all(inner >= 0, axis=1)
    F = np.sort(source.faces, axis=1)
    Q = np.sort(inner[ok], axis=1)
    rows, inverse = unique_id_rows(np.vstack([F, Q]), source.n_vertices, return_inverse=True)
    inverse = inverse.ravel()
    face_of_row = np.full(rows.shape[0], -1, dtype=np.int64)
    face_of_row[inverse[: F.shape[0]]] = np.arange(F.shape[0])
    face = np.full(corners.shape[0], -1, dtype=np.int64)
    face[ok] = face_of_row[inverse[F.shape[0] :]]
    found = face >= 0
    out = np.zeros((corners.shape[0], 3))
    # reorder the weights to the face's own corner order
    same = source.faces[face[found]][:, :, None] == inner[found][:, None, :]
    out[found] = np.einsum("nkj,nj->nk", same, bary[found])
    return SurfacePoints(face, out), found

"""Elastic refinement of a vertex map: the source bent as rigidly as possible onto the target.

A spectral map is right at coarse scale and noisy at the scale of a few edges: its images of
neighbouring source vertices scatter around the true ones. Here the source mesh is deformed
onto the target, with

- an as-rigid-as-possible (ARAP) energy over the source's edges (cotangent weights, one
  best-fit rotation per vertex), which keeps the deformed source locally isometric to the
  source;
- an anchor term pulling each deformed vertex to its image under the given map (weight
  ``w_anchor`` times the data weight), which keeps the coarse answer;
- a point-to-plane term to the nearest target vertex, where the normals agree (cosine above
  ``min_normal_cos``), which lays the deformed source onto the target surface.

The data weight grows over ``data_weights`` (stiff first, then closer to the data), with
``inner`` alternations of rotations and a conjugate-gradient global solve per weight. The
refined map sends each source vertex to the target vertex nearest its deformed position. It
cannot repair a wrong map (a flip stays a flip: the anchors hold it).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import igl
import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import LinearOperator, cg
from scipy.spatial import cKDTree

from nrp_core.errors import NRPInputError
from nrp_core.mesh.closest_point import closest_point_barycentric
from nrp_core.mesh.frame import canonical_frame, on_grid
from nrp_core.mesh.shape import Shape, area_weighted_vertex_normals
from nrp_core.progress import tick
from nrp_core.spectral.laplacian import stiffness_and_mass


@dataclass
class ElasticResult:
    """``T (n_source_internal,) int64``: refined target vertex per source vertex;
    ``deformed (n_source_internal, 3) float64``: the deformed source, in target units;
    ``distortion``: the final ARAP energy relative to the weighted squared edge lengths
    (0 for a rigid motion; a map that swaps or twists parts must stretch the source);
    ``gap``: mean distance from the deformed source to its nearest target vertices, per
    sqrt(target area)."""

    T: np.ndarray
    deformed: np.ndarray
    distortion: float = 0.0
    gap: float = 0.0


def _edges(stiffness: sp.spmatrix) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Undirected edges ``(i, j)`` and their cotangent weights, floored at 1% of the mean
    (obtuse triangles give negative weights, which ARAP cannot use)."""
    upper = sp.triu(stiffness, 1).tocoo()
    w = -upper.data
    return upper.row.astype(np.int64), upper.col.astype(np.int64), np.maximum(w, 1e-2 * np.mean(np.abs(w)))


def _rotations(
    rest_edges: np.ndarray, edges_now: np.ndarray, w: np.ndarray, inc_i: sp.csr_matrix, inc_j: sp.csr_matrix, n: int
) -> np.ndarray:
    """Per-vertex best-fit rotations ``(n, 3, 3)`` from rest to current edge vectors ``(m, 3)``."""
    P = (w[:, None, None] * rest_edges[:, :, None] * edges_now[:, None, :]).reshape(-1, 9)
    cov = (inc_i @ P + inc_j @ P).reshape(n, 3, 3)
    U, _, Vt = np.linalg.svd(cov)
    R = np.einsum("nji,nkj->nik", Vt, U)  # V U^T
    flip = np.linalg.det(R) < 0  # a reflection: flip the axis of the smallest singular value
    if flip.any():
        Vt[flip, 2, :] *= -1
        R[flip] = np.einsum("nji,nkj->nik", Vt[flip], U[flip])
    return R


#: Points queried at once by :func:`surface_points_near` (more are queried in chunks, with
#: progress ticks between them).
CLOSEST_POINT_CHUNK = 100_000


def surface_points_near(points: np.ndarray, target: Shape) -> tuple[np.ndarray, np.ndarray]:
    """Closest points on the target surface to ``points (n, 3)``: ``(face (n,) int64, bary (n, 3))``,
    target internal faces and barycentric weights of their corners (rows sum to 1)."""
    V = np.asarray(target.vertices, dtype=np.float64)
    F = np.asarray(target.faces, dtype=np.int64)
    P = np.asarray(points, dtype=np.float64)
    if len(P) <= CLOSEST_POINT_CHUNK:
        _, face, closest = igl.point_mesh_squared_distance(P, V, F)
    else:  # one tree, queried in chunks: progress moves and Esc is heard on large meshes
        tree = igl.AABB()
        tree.init(V, F)
        face = np.empty(len(P), dtype=np.int64)
        closest = np.empty((len(P), 3))
        for start in range(0, len(P), CLOSEST_POINT_CHUNK):
            part = slice(start, start + CLOSEST_POINT_CHUNK)
            _, face[part], closest[part] = tree.squared_distance(V, F, np.ascontiguousarray(P[part]))
            tick(start / len(P), "closest points")
    face = np.asarray(face, dtype=np.int64).ravel()
    corners = F[face]
    bary = closest_point_barycentric(closest, V[corners[:, 0]], V[corners[:, 1]], V[corners[:, 2]])
    return face, bary


def elastic_refine(
    source: Shape,
    target: Shape,
    T: np.ndarray,
    *,
    data_weights: tuple = (0.2, 1.0, 5.0),
    inner: int = 5,
    w_anchor: float = 0.01,
    min_normal_cos: float = 0.5,
    cg_tol: float = 1e-5,
    cg_maxiter: int = 200,
    scale: float | None = None,
    weight_vertices: int | None = None,
) -> ElasticResult:
    """Refine ``T`` ``(n_source_internal,) int64`` (target internal vertex per source vertex,
    all matched) by deforming the source onto the target; see the module docstring.

    The source is first scaled by ``scale`` (default: to the target's area, so whole shapes
    of any scale work; a part needs the part-to-whole scale, e.g. its rigid placement's).
    ``data_weights``: the schedule of the data weight (per unit vertex area, relative to the
    dimensionless cotangent weights); ``inner``: alternations per weight; ``w_anchor``: the
    anchor term's share of the data weight; ``min_normal_cos``: point-to-plane pairs whose
    normals disagree more are ignored (an arm lying on the hip must not snap to the hip).
    ``weight_vertices``: None weighs the data per vertex (normalised to a mean of 1), so on a
    finer mesh the data pull harder against the ARAP energy, which does not depend on the
    resolution; a count N scales the data weights by ``min(1, N / n)``, as if the source had
    N vertices.
    """
    source.require_faces("elastic refinement")
    target.require_faces("elastic refinement")
    T = np.asarray(T, dtype=np.int64)
    n = source.n_vertices
    if T.shape != (n,) or (T < 0).any() or (T >= target.n_vertices).any():
        raise NRPInputError(
            "elastic refinement needs a complete vertex map (one target vertex per source vertex). "
            "Fix: use it on full-mode maps only."
        )
    # both shapes in their canonical frames (unit = the target's sqrt area), on a 2^-30 grid:
    # a moved or rescaled input then gives bit-identical coordinates (the alternations below,
    # with their nearest-vertex and normal tests, would amplify even rounding differences)
    centre, axes, unit = canonical_frame(np.asarray(target.vertices, dtype=np.float64), target.faces)
    VT = on_grid((np.asarray(target.vertices, dtype=np.float64) - centre) @ axes / unit)
    scale = np.sqrt(target.area / source.area) if scale is None else float(scale)
    c_s, axes_s, _ = canonical_frame(np.asarray(source.vertices, dtype=np.float64), source.faces)
    VS = on_grid((np.asarray(source.vertices, dtype=np.float64) - c_s) @ axes_s * (scale / unit))
    # the weights from the canonical coordinates too (the user's would differ by rounding)
    S, mass, _ = stiffness_and_mass(dataclasses.replace(source, vertices=VS, _memo={}))
    i, j, w = _edges(S)
    m = i.shape[0]
    Lp = sp.coo_matrix((np.r_[-w, -w], (np.r_[i, j], np.r_[j, i])), shape=(n, n)).tocsr()
    Lp = (Lp - sp.diags(np.asarray(Lp.sum(axis=1)).ravel())).tocsr()  # positive semidefinite graph Laplacian
    area = np.asarray(mass).ravel()
    area = area / area.mean()
    if weight_vertices is not None:
        area = area * min(1.0, float(weight_vertices) / n)
    rest = VS[i] - VS[j]
    inc_i = sp.csr_matrix((np.ones(m), (i, np.arange(m))), shape=(n, m))
    inc_j = sp.csr_matrix((np.ones(m), (j, np.arange(m))), shape=(n, m))
    tree = cKDTree(VT)
    NT = area_weighted_vertex_normals(VT, target.faces)
    K3 = sp.block_diag([Lp, Lp, Lp], format="csr")
    anchors = VT[T]
    X = anchors.copy()
    total = len(data_weights) * inner
    for round_, mu in enumerate(data_weights):
        for step in range(inner):
            done = round_ * inner + step  # alternations finished
            near = T if step == 0 and mu == data_weights[0] else tree.query(X)[1]
            normals = NT[near]
            agree = np.sum(area_weighted_vertex_normals(X, source.faces) * normals, axis=1) > min_normal_cos
            wp = np.sqrt(area * mu * agree)
            R = _rotations(rest, X[i] - X[j], w, inc_i, inc_j, n)
            be = 0.5 * w[:, None] * np.einsum("mab,mb->ma", R[i] + R[j], rest)
            b = inc_i @ be - inc_j @ be
            Nrow = sp.hstack([sp.diags(normals[:, c] * wp) for c in range(3)], format="csr")
            wa = np.tile(area * mu * w_anchor, 3)
            A = (K3 + Nrow.T @ Nrow + sp.diags(wa)).tocsr()
            rhs = b.T.ravel() + Nrow.T @ (wp * np.sum(normals * VT[near], axis=1)) + wa * anchors.T.ravel()
            d = A.diagonal()
            precond = LinearOperator(A.shape, matvec=lambda x, d=d: x / d)
            iterations = [0]

            def cg_tick(_x, done=done, iterations=iterations):  # within an alternation: halfway every 20 steps
                iterations[0] += 1
                tick(done=(done + 1.0 - 0.5 ** (iterations[0] / 20.0)) / total, detail=f"elastic {done + 1}/{total}")

            x, _ = cg(A, rhs, x0=X.T.ravel(), rtol=cg_tol, maxiter=cg_maxiter, M=precond, callback=cg_tick)
            tick(done=(done + 1.0) / total, detail=f"elastic {done + 1}/{total}")
            X = x.reshape(3, n).T
    R = _rotations(rest, X[i] - X[j], w, inc_i, inc_j, n)
    resid = (X[i] - X[j]) - np.einsum("mab,mb->ma", R[i], rest)
    distortion = float(np.sum(w * np.sum(resid**2, axis=1)) / np.sum(w * np.sum(rest**2, axis=1)))
    dist, near = tree.query(X)
    deformed = X * unit @ axes.T + centre  # back in the target's units and placement
    return ElasticResult(near.astype(np.int64), deformed, distortion, float(np.mean(dist)))

"""UV transfer with seams handled: the UV island is chosen per target face.

Per-corner UVs of the source (one (u, v) per polygon corner, Blender's loops) are read
at each target vertex's surface point on the source. A target triangle whose corners
land on both sides of a seam (different islands, or the two edges of one cut) would
otherwise be stretched across the UV sheet; instead each target face picks a
reference corner and keeps its chart (the source faces within a few UV-continuous
steps of where that corner landed), and the corners that landed outside the chart are
re-projected onto its nearest triangle (closest point in 3-D).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from nrp_core.errors import NRPInputError
from nrp_core.maps import Map
from nrp_core.mesh.neighbourhoods import vertex_faces
from nrp_core.mesh.shape import Shape
from nrp_core.transfer.fields import surface_points_for
from nrp_core.transfer.surface_points import SurfacePoints, closest_point_barycentric


def uv_adjacency(faces: np.ndarray, tri_uv: np.ndarray, tol: float = 1e-6) -> sp.csr_matrix:
    """``(m, m)`` symmetric 0/1 matrix: triangles that share an edge with equal UVs at both
    of its ends (UV-continuous neighbours). ``tri_uv``: ``(m, 3, 2)`` per-corner UVs."""
    m = len(faces)
    fe = np.concatenate([np.stack([faces[:, i], faces[:, (i + 1) % 3]], 1) for i in range(3)])  # (3m, 2)
    ue = np.concatenate([np.stack([tri_uv[:, i], tri_uv[:, (i + 1) % 3]], 1) for i in range(3)])  # (3m, 2, 2)
    face_of = np.tile(np.arange(m), 3)
    swap = fe[:, 0] > fe[:, 1]
    fe = np.where(swap[:, None], fe[:, ::-1], fe)
    ue = np.where(swap[:, None, None], ue[:, ::-1], ue)
    q = np.round(ue.reshape(len(ue), 4) / tol).astype(np.int64)  # quantised UVs of the two ends
    key = np.concatenate([fe, q], axis=1)
    _, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    order = np.argsort(inv, kind="stable")
    same = inv[order][1:] == inv[order][:-1]
    a, b = face_of[order][1:][same], face_of[order][:-1][same]
    g = sp.coo_matrix((np.ones(2 * a.size), (np.r_[a, b], np.r_[b, a])), shape=(m, m)).tocsr()
    g.data[:] = 1.0
    return g


def uv_islands(faces: np.ndarray, tri_uv: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """Island id ``(m,) int64`` per triangle (connected components of :func:`uv_adjacency`)."""
    _, labels = connected_components(uv_adjacency(faces, tri_uv, tol), directed=False)
    return labels.astype(np.int64)


def _chart_neighbourhood(adj: sp.csr_matrix, hops: int) -> sp.csr_matrix:
    """Faces reachable from each face within ``hops`` UV-continuous steps (incl. itself)."""
    m = adj.shape[0]
    step = (adj + sp.identity(m, format="csr")).tocsr()
    reach = step.copy()
    for _ in range(hops - 1):
        reach = (reach @ step).tocsr()
        reach.data[:] = 1.0
    return reach


def _project_into_chart(
    source: Shape, positions: np.ndarray, rows: sp.csr_matrix, row_of: np.ndarray, fallback: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Closest point (3-D) to each of ``positions`` ``(r, 3)`` among the faces listed in
    ``rows[row_of[i]]``. Returns ``(face (r,), bary (r, 3))``; ``fallback`` faces where empty."""
    sub = rows[row_of].tocoo()
    row, cand = sub.row, sub.col.astype(np.int64)
    tri = source.vertices[source.faces[cand]]
    p = positions[row]
    b = closest_point_barycentric(p, tri[:, 0], tri[:, 1], tri[:, 2])
    d = np.sum((np.einsum("kj,kjd->kd", b, tri) - p) ** 2, 1)
    order = np.lexsort((d, row))
    first = np.ones(order.size, dtype=bool)
    first[1:] = row[order][1:] != row[order][:-1]
    best = order[first]
    face = np.asarray(fallback, dtype=np.int64).copy()
    bary = np.tile([1.0, 0.0, 0.0], (len(face), 1))
    face[row[best]] = cand[best]
    bary[row[best]] = b[best]
    return face, bary


def transfer_uvs(
    vertex_map: Map | np.ndarray,
    source: Shape,
    target: Shape,
    source_uv: np.ndarray,
    *,
    points: SurfacePoints | None = None,
    k: int = 40,
    hops: int = 3,
) -> np.ndarray:
    """Target per-corner UVs ``(n_target_corners, 2) float64`` from the source's.

    ``source_uv``: ``(n_source_corners, 2)`` in the source's flat corner order (the order
    of ``Shape.face_corners``, i.e. Blender loops). ``vertex_map`` maps TARGET -> SOURCE.
    Corners of target faces without a counterpart are NaN. ``hops``: how many
    UV-continuous face steps count as "the same chart" around a face's reference corner.
    """
    if source.face_corners is None or target.face_corners is None:
        raise NRPInputError("UV transfer needs meshes with faces on both sides. Fix: pass surfaces, not point clouds.")
    source_uv = np.asarray(source_uv, dtype=np.float64)
    n_sc = int(source.face_corners.max(initial=-1)) + 1
    if source_uv.ndim != 2 or source_uv.shape[1] != 2 or source_uv.shape[0] < n_sc:
        raise NRPInputError(
            f"source UVs have shape {source_uv.shape}; expected ({n_sc}, 2), one per face corner. "
            "Fix: pass the UV layer's per-corner (loop) coordinates."
        )
    if points is None:
        points = surface_points_for(vertex_map, source, target, k=k)
    tri_uv = source_uv[source.face_corners]  # (m_s, 3, 2)
    adj = uv_adjacency(source.faces, tri_uv)
    chart = _chart_neighbourhood(adj, hops)
    tf = target.faces
    valid_face = np.all(points.valid[tf], axis=1)
    face_pt = np.where(valid_face[:, None], points.face[tf], 0)  # (m_t, 3)
    bary_pt = points.bary[tf].copy()  # (m_t, 3, 3)
    # Each target face keeps the chart of the source face under its centre; corners that
    # landed outside that chart are re-projected into it.
    t_idx = np.flatnonzero(valid_face)
    pos = points.positions(source)
    centre = pos[tf[t_idx]].mean(axis=1)  # (r, 3)
    VF = vertex_faces(source.faces, source.n_vertices)
    near = (VF.T @ VF).tocsr()  # faces sharing a vertex
    cand = (near[face_pt[t_idx, 0]] + near[face_pt[t_idx, 1]] + near[face_pt[t_idx, 2]]).tocsr()
    ref_face = np.zeros(len(tf), dtype=np.int64)
    ref_face[t_idx], _ = _project_into_chart(source, centre, cand, np.arange(len(t_idx)), face_pt[t_idx, 0])
    inside = np.ones((len(tf), 3), dtype=bool)
    for c in range(3):
        inside[t_idx, c] = np.asarray(chart[ref_face[t_idx], face_pt[t_idx, c]]).ravel() > 0
    need = valid_face[:, None] & ~inside
    if need.any():
        tri_idx, corner_idx = np.nonzero(need)
        r = ref_face[tri_idx]
        f_new, b_new = _project_into_chart(source, pos[tf[tri_idx, corner_idx]], chart, r, r)
        face_pt[tri_idx, corner_idx] = f_new
        bary_pt[tri_idx, corner_idx] = b_new
    uv = np.full((len(tf), 3, 2), np.nan)
    okf = valid_face
    uv[okf] = np.einsum("tcj,tcjd->tcd", bary_pt[okf], tri_uv[face_pt[okf]])
    n_tc = int(target.face_corners.max(initial=-1)) + 1
    out = np.full((n_tc, 2), np.nan)
    out[target.face_corners.reshape(-1)] = uv.reshape(-1, 2)
    return out

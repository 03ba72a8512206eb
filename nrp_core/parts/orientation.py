"""Whether a dense part map preserves orientation (a mirror image reverses it).

Local isometry cannot tell a left leg from a right one; orientation can: for every
query triangle whose three corners are matched to distinct target vertices, the mapped
triangle's normal is compared with the target's vertex normals there. Both meshes'
windings define their orientation (consistently wound meshes, e.g. outward normals).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from nrp_core.mesh.shape import Shape


def orientation_fraction(query: Shape, target: Shape, f: np.ndarray) -> float:
    """Fraction (area weighted) of fully matched query triangles mapped orientation-preservingly.

    ``f (n_q,) int64``: target vertex per query vertex or -1. Returns 0.5 when no
    triangle is fully matched (undecided).
    """
    tri = f[query.faces]
    ok = (tri >= 0).all(axis=1)
    ok &= (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])
    if not ok.any():
        return 0.5
    tri = tri[ok]
    x = target.vertices
    nm = np.cross(x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]])
    nt = target.vertex_normals[tri].sum(axis=1)
    w = query.face_areas[ok]
    good = np.einsum("ij,ij->i", nm, nt) > 0
    return float((w * good).sum() / max(w.sum(), 1e-300))


def sparse_orientation(query: Shape, target: Shape, cq: np.ndarray, ct: np.ndarray, neighbours: int = 4) -> float:
    """Orientation agreement of a sparse correspondence set ``(cq, ct)`` (query / target vertices).

    Triangles are formed from each query point and pairs of its ``neighbours`` nearest
    cluster points (Euclidean, on the query); a triangle counts as preserved when the
    sign of its normal against the query vertex normal equals the sign of the mapped
    triangle against the target normal. Returns the fraction preserved (0.5 if undecided).
    """
    cq = np.asarray(cq, dtype=np.int64)
    ct = np.asarray(ct, dtype=np.int64)
    if cq.size < 3:
        return 0.5
    xq = query.vertices[cq]
    xt = target.vertices[ct]
    kk = min(neighbours + 1, cq.size)
    _, nb = cKDTree(xq).query(xq, k=kk)
    votes, total = 0.0, 0.0
    for i in range(1, kk):
        for j in range(i + 1, kk):
            a, b, c = np.arange(cq.size), nb[:, i], nb[:, j]
            sq = np.einsum("ij,ij->i", np.cross(xq[b] - xq[a], xq[c] - xq[a]), query.vertex_normals[cq[a]])
            st = np.einsum("ij,ij->i", np.cross(xt[b] - xt[a], xt[c] - xt[a]), target.vertex_normals[ct[a]])
            w = (np.abs(sq) > 0) & (np.abs(st) > 0)
            votes += float(((np.sign(sq) == np.sign(st)) & w).sum())
            total += float(w.sum())
    return votes / total if total > 0 else 0.5

"""Consistent face orientation: which triangles wind against their neighbours.

Two triangles that share an edge agree when they run along it in opposite directions. Scans
and hand-edited meshes carry patches of flipped triangles; they spoil vertex normals (and so
SHOT and every orientation test) and libigl's edge collapses, which assume an oriented
surface, fail on them without bound on memory.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order, connected_components

from nrp_core.mesh.edge_slots import paired_slots, slot_ends


def orientation_flips(
    faces: np.ndarray, n_vertices: int, face_areas: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The triangles to flip so that every patch joined by manifold edges is consistently
    oriented, and the triangles of patches that cannot be (non-orientable, e.g. a Moebius strip).

    Parameters
    ----------
    faces : ``(m, 3)`` int, vertex ids in ``0..n_vertices-1``.
    n_vertices : number of vertices.
    face_areas : ``(m,)`` float, optional weights: in each orientable patch the orientation
        of the larger total area is kept (default: the larger face count).

    Returns
    -------
    flip : ``(m,) bool``, the triangles whose winding disagrees with their patch's majority.
    non_orientable : ``(m,) bool``, the triangles of patches no choice of flips makes
        consistent (never flipped).

    Patches are joined across edges that exactly two triangles share; edges of one or of
    three and more triangles join nothing. The result depends on the faces, not on their order.
    """
    F = np.asarray(faces, np.int64).reshape(-1, 3)
    m = len(F)
    none = np.zeros(m, dtype=bool)
    if m == 0:
        return none, none.copy()
    n = int(max(n_vertices, int(F.max()) + 1))
    start, _ = slot_ends(F)
    s1, s2 = paired_slots(F, n)  # manifold edges
    f1, f2 = s1 % m, s2 % m
    agree = start[s1] != start[s2]  # opposite directions along the edge
    # two copies of every face, one per winding; an edge joins equal windings where the faces
    # agree and opposite windings where they do not
    rows = np.concatenate([f1, f1 + m])
    cols = np.concatenate([np.where(agree, f2, f2 + m), np.where(agree, f2 + m, f2)])
    graph = sp.coo_matrix((np.ones(rows.size, np.int8), (rows, cols)), shape=(2 * m, 2 * m))
    _, label = connected_components(graph, directed=False)
    as_is, flipped = label[:m], label[m:]
    non_orientable = as_is == flipped
    patch = np.minimum(as_is, flipped)  # one id per patch of faces
    in_first_class = as_is == patch
    w = np.ones(m) if face_areas is None else np.asarray(face_areas, np.float64).reshape(m)
    size = 2 * m
    first_weight = np.bincount(patch, weights=np.where(in_first_class, w, 0.0), minlength=size)
    other_weight = np.bincount(patch, weights=np.where(in_first_class, 0.0, w), minlength=size)
    keep_first = first_weight[patch] >= other_weight[patch]
    # a tie keeps the class holding the patch's lowest-keyed face, which does not depend on face order
    tie = first_weight[patch] == other_weight[patch]
    if tie.any():
        face_key = _face_keys(F, n)
        lowest = np.full(size, np.iinfo(np.int64).max)
        np.minimum.at(lowest, patch, face_key)
        holder_first = np.zeros(size, dtype=bool)
        is_lowest = face_key == lowest[patch]
        holder_first[patch[is_lowest]] = in_first_class[is_lowest]
        keep_first = np.where(tie, holder_first[patch], keep_first)
    flip = (in_first_class != keep_first) & ~non_orientable
    if non_orientable.any():
        flip |= _tree_flips(F, n, f1, f2, agree, non_orientable, w)
    return flip, non_orientable


def _face_keys(F: np.ndarray, n: int) -> np.ndarray:
    """``(m,) int64``: one key per face from its sorted corners (``n <= 2M`` vertices: fits
    int64), independent of the face order and of its winding."""
    return np.sort(F, axis=1) @ np.array([n * n, n, 1], dtype=np.int64)


def _tree_flips(
    F: np.ndarray, n: int, f1: np.ndarray, f2: np.ndarray, agree: np.ndarray, patch_faces: np.ndarray, w: np.ndarray
) -> np.ndarray:
    """Flips that orient each non-orientable patch along a breadth-first tree of its faces
    from its lowest-keyed face (what is left inconsistent lies on a seam), keeping the larger
    area's winding: ``(m,) bool``."""
    m = len(F)
    inside = patch_faces[f1] & patch_faces[f2]
    a, b, same = f1[inside], f2[inside], agree[inside]
    # 1 where the two faces agree, 2 where they do not (0 is no edge)
    relation = sp.coo_matrix((np.where(same, 1, 2).astype(np.int8), (a, b)), shape=(m, m)).tocsr()
    relation = relation.maximum(relation.T).tocsr()
    graph = (relation > 0).astype(np.int8)
    _, patch = connected_components(graph, directed=False)
    face_key = _face_keys(F, n)
    flip = np.zeros(m, dtype=bool)
    for p in np.unique(patch[patch_faces]):
        members = np.flatnonzero(patch == p)
        root = members[np.argmin(face_key[members])]
        order, pred = breadth_first_order(graph, root, directed=False, return_predecessors=True)
        # parity to the root by pointer jumping: each face's hop parity, then doubled up the tree
        up = np.arange(m)
        up[order[1:]] = pred[order[1:]]
        parity = np.zeros(m, dtype=bool)
        parity[order[1:]] = np.asarray(relation[order[1:], pred[order[1:]]]).reshape(-1) == 2
        for _ in range(int(np.ceil(np.log2(max(len(members), 2)))) + 1):
            parity = parity ^ parity[up]
            up = up[up]
        turned = parity[members]
        keep_root = w[members][~turned].sum() >= w[members][turned].sum()
        flip[members] = turned if keep_root else ~turned
    return flip


def same_direction_edges(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """``(m,) bool``: the triangles with an edge that another triangle runs along in the same
    direction (what consistent orientation forbids). ``faces (m, 3)`` int."""
    F = np.asarray(faces, np.int64).reshape(-1, 3)
    m = len(F)
    if m == 0:
        return np.zeros(0, dtype=bool)
    n = int(max(n_vertices, int(F.max()) + 1))
    start, end = slot_ends(F)
    directed = start * n + end
    _, inverse, counts = np.unique(directed, return_inverse=True, return_counts=True)
    return (counts[inverse] > 1).reshape(3, m).any(axis=0)

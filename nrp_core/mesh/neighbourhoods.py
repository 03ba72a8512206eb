"""Topological neighbourhoods on triangle meshes (edge rings, vertex-face incidence)."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def triangle_edges(triangles: np.ndarray, n: int) -> np.ndarray:
    """``(e, 2) int64`` unique undirected edges of ``triangles (m, 3)`` over ``n`` vertices, smaller id first."""
    t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    e = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
    key = np.unique(e[:, 0] * n + e[:, 1])
    return np.stack([key // n, key % n], axis=1)


def adjacency(edges: np.ndarray, n: int) -> sp.csr_matrix:
    """Symmetric ``(n, n)`` 0/1 vertex adjacency from unique edges ``(e, 2)``."""
    rows = np.r_[edges[:, 0], edges[:, 1]]
    cols = np.r_[edges[:, 1], edges[:, 0]]
    return sp.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(n, n))


def ring_pairs(edges: np.ndarray, n: int, rings: int) -> tuple[np.ndarray, np.ndarray]:
    """All ordered pairs ``(a, b)``, a != b, with b within ``rings`` edges of a: two ``(p,) int64``."""
    adj = adjacency(edges, n)
    reach = adj + sp.identity(n, format="csr")
    step = reach.copy()
    for _ in range(max(rings, 1) - 1):
        reach = (reach @ step).tocsr()
        reach.data[:] = 1.0
    reach = reach.tocoo()
    off = reach.row != reach.col
    return reach.row[off].astype(np.int64), reach.col[off].astype(np.int64)


def vertex_faces(faces: np.ndarray, n: int) -> sp.csr_matrix:
    """``(n, m)`` 0/1 incidence: row v lists the faces that use vertex v."""
    m = len(faces)
    rows = faces.reshape(-1)
    cols = np.repeat(np.arange(m), 3)
    return sp.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(n, m))

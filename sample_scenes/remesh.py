"""Independent meshes of one implicit rest surface.

Each call of :func:`mesh_rest_surface` runs marching cubes on a grid with its own
spacing, rotation and offset (all drawn from the caller's generator), keeps the
largest component, improves the triangles by a few steps of tangential smoothing
with re-projection onto the zero set, and finally shuffles the vertex order. Two
calls therefore share no connectivity and no vertex order, but every vertex of both
lies on the same rest surface: its rest position is its ground-truth identity.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from sample_scenes.sdf import Model


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random ``(3, 3)`` rotation (QR of a Gaussian matrix, sign-fixed)."""
    q, r = np.linalg.qr(rng.standard_normal((3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def _marching_cubes(model: Model, spacing: float, rot: np.ndarray, offset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    import igl

    corners = model.bound_corners() @ rot  # coordinates in the grid frame (columns of rot = grid axes)
    lo = corners.min(0) - 2 * spacing + offset * spacing
    n = np.ceil((corners.max(0) + 2 * spacing - lo) / spacing).astype(int) + 1
    ix, iy, iz = (np.arange(k, dtype=np.float64) for k in n)
    gx, gy, gz = np.meshgrid(ix, iy, iz, indexing="ij")
    local = np.stack([gx.ravel(order="F"), gy.ravel(order="F"), gz.ravel(order="F")], axis=1) * spacing + lo
    gv = np.ascontiguousarray(local @ rot.T)
    s = model.sdf(gv)
    v, f, _ = igl.marching_cubes(s, gv, int(n[0]), int(n[1]), int(n[2]), 0.0)
    return np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64)


def _clean(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Largest component, no degenerate faces or unused vertices, outward orientation."""
    from nrp_core.mesh import make_shape

    s = make_shape(v, f, name="marching-cubes")
    v, f = s.vertices, s.faces
    if s.component_labels is not None and s.n_components > 1:
        big = np.argmax(np.bincount(s.component_labels))
        keep = s.component_labels == big
        new = np.cumsum(keep) - 1
        f = new[f[keep[f[:, 0]]]]
        v = v[keep]
    vol = np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])).sum()
    if vol < 0:
        f = f[:, ::-1].copy()
    return v, f


def vertex_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """``(n, 3)`` unit area-weighted vertex normals."""
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, f[:, k], fn)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def adjacency(n: int, f: np.ndarray) -> sp.csr_matrix:
    """``(n, n)`` symmetric 0/1 vertex adjacency of triangles ``f``."""
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    a = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    a = a + a.T
    a.data[:] = 1.0
    return a


def smooth_on_surface(model: Model, v: np.ndarray, f: np.ndarray, iterations: int = 4, step: float = 0.5) -> np.ndarray:
    """Tangential Laplacian smoothing, each step projected back onto the zero set."""
    a = adjacency(len(v), f)
    deg = np.asarray(a.sum(axis=1)).ravel()
    for _ in range(iterations):
        n = vertex_normals(v, f)
        d = a @ v / deg[:, None] - v
        d -= (d * n).sum(1, keepdims=True) * n
        v = model.project(v + step * d, iterations=2)
    return v


def mesh_rest_surface(
    model: Model, spacing: float, rng: np.random.Generator, smooth: int = 4
) -> tuple[np.ndarray, np.ndarray]:
    """A fresh mesh of the model's rest surface: ``(V (n, 3) float64, F (m, 3) int64)``.

    ``spacing``: marching-cubes grid step (model units). The grid's rotation and
    sub-cell offset come from ``rng``; the vertex order is a random permutation.
    """
    rot = random_rotation(rng)
    offset = rng.uniform(0.0, 1.0, size=3)
    v, f = _marching_cubes(model, spacing, rot, offset)
    v, f = _clean(v, f)
    v = model.project(v, iterations=2)
    v = smooth_on_surface(model, v, f, iterations=smooth)
    perm = rng.permutation(len(v))
    inv = np.empty_like(perm)
    inv[perm] = np.arange(len(perm))
    v = v[perm]
    f = inv[f]
    f = f[rng.permutation(len(f))]
    return np.ascontiguousarray(v), np.ascontiguousarray(f)


def largest_component_mask(n: int, f: np.ndarray) -> np.ndarray:
    """``(n,) bool``: vertices of the largest connected component of faces ``f``."""
    if len(f) == 0:
        return np.zeros(n, dtype=bool)
    _, labels = connected_components(adjacency(n, f), directed=False)
    used = np.zeros(n, dtype=bool)
    used[f.ravel()] = True
    counts = np.bincount(labels[used], minlength=labels.max() + 1)
    return (labels == np.argmax(counts)) & used

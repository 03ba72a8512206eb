"""Baselines that users run today, for benchmarks and sanity checks.

- :func:`nearest_point_map`: each source vertex takes the nearest target vertex in space,
  with the objects where they are (what Blender's Data Transfer modifier does with
  "Nearest" vertex mapping);
- :func:`rigid_icp_map`: centre, scale to equal sqrt(area), align principal axes (all 4
  proper sign choices tried), then rigid ICP; then nearest vertex.

Both return ``(n_source,) int64`` internal target vertices (no -1).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from nrp_core.mesh.shape import Shape


def nearest_point_map(source: Shape, target: Shape) -> np.ndarray:
    """Nearest target vertex (Euclidean, model space) per source vertex, ``(n1,) int64``."""
    _, idx = cKDTree(target.vertices).query(source.vertices, workers=-1)
    return idx.astype(np.int64)


def _procrustes(X: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation ``R (3,3)`` and translation ``t (3,)`` minimising ``||X R^T + t - Y||``."""
    mx, my = X.mean(0), Y.mean(0)
    U, _, Vt = np.linalg.svd((X - mx).T @ (Y - my))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return R, my - mx @ R.T


def rigid_icp_map(source: Shape, target: Shape, n_iter: int = 30, n_points: int = 3000, seed: int = 0) -> np.ndarray:
    """Rigid ICP after centring, sqrt(area) scaling and principal-axis alignment; ``(n1,) int64``."""
    X = (source.vertices - source.vertices.mean(0)) / max(source.sqrt_area, 1e-300)
    Y = (target.vertices - target.vertices.mean(0)) / max(target.sqrt_area, 1e-300)
    tree = cKDTree(Y)
    rng = np.random.default_rng(seed)
    sub = rng.choice(X.shape[0], size=min(n_points, X.shape[0]), replace=False)
    _, ex = np.linalg.eigh(X.T @ X)
    _, ey = np.linalg.eigh(Y.T @ Y)
    best = (np.inf, None)
    for sx in ([1, 1, 1], [-1, -1, 1], [-1, 1, -1], [1, -1, -1]):
        R = ey @ np.diag(sx) @ ex.T  # proper rotation taking source axes to target axes
        if np.linalg.det(R) < 0:
            R = ey @ np.diag(sx) @ np.diag([1, 1, -1]) @ ex.T
        t = np.zeros(3)
        for _ in range(n_iter):
            Z = X[sub] @ R.T + t
            d, j = tree.query(Z, workers=-1)
            R, t = _procrustes(X[sub], Y[j])
        d, _ = tree.query(X[sub] @ R.T + t, workers=-1)
        err = float(np.mean(d**2))
        if err < best[0]:
            best = (err, (R, t))
    R, t = best[1]
    _, idx = tree.query(X @ R.T + t, workers=-1)
    return idx.astype(np.int64)

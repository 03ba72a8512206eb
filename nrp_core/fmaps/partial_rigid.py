"""Global rigid placement of a part on a whole: multi-start trimmed ICP (no features).

PFARM-like parts (scans cut from a body, re-meshed, in an arbitrary rigid pose) are often
close to a rigid copy of their region on the whole. The spectral C-step of
:mod:`nrp_core.fmaps.partial` sees none of that: the part's eigenfunctions are distorted by
the cut and by the scan's meshing. A rigid placement, found
without any correspondence, is a good initial map for the rectangular ZoomOut.

:func:`rigid_placements` runs trimmed point-to-point ICP from many starts at once (all
rotations of the icosahedral group, 60, times the part's centroid placed at farthest-point
samples of the whole), batched over starts: every iteration is one k-d tree query of
``n_starts * n_points`` points and one batched 6x6 point-to-plane solve (a few clipped-scale
point-to-point Kabsch steps at the end). The worst starts are dropped on the
way; the survivors are returned best first with their trimmed residual. Rotations are proper
(det +1), so a rigid placement never mirrors the part (no left/right flip by construction).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from nrp_core.errors import NRPInputError
from nrp_core.geodesics.fps import farthest_point_samples
from nrp_core.mesh.shape import area_weighted_vertex_normals


@dataclass
class Placement:
    """A rigid map ``x -> x @ R.T + t`` of part coordinates into whole coordinates.

    ``R (3, 3) float64`` proper rotation, ``t (3,) float64`` (whole units); ``residual``:
    trimmed mean distance to the whole, in units of the whole's sqrt(area)."""

    R: np.ndarray
    t: np.ndarray
    residual: float

    def apply(self, x: np.ndarray) -> np.ndarray:
        """``(n, 3)`` points in part coordinates -> whole coordinates."""
        return x @ self.R.T + self.t


def _vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``(n, 3)`` unit area-weighted vertex normals (sign irrelevant for point-to-plane)."""
    n = area_weighted_vertex_normals(vertices, faces)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def _batched_kabsch(
    X: np.ndarray, Y: np.ndarray, w: np.ndarray, scale_range: tuple[float, float] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Weighted best rotations/translations ``Y ~ X R^T + t`` for ``X, Y (B, m, 3)``, ``w (B, m)``.

    With ``scale_range = (lo, hi)`` the returned ``R`` is ``s * rotation`` with the Umeyama
    scale ``s`` clipped to ``[lo, hi]`` (a scan and a template of one body differ slightly in scale)."""
    ws = w.sum(axis=1, keepdims=True) + 1e-300
    mx = (w[..., None] * X).sum(1) / ws
    my = (w[..., None] * Y).sum(1) / ws
    H = np.einsum("bm,bmi,bmj->bij", w, X - mx[:, None], Y - my[:, None])
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.einsum("bij,bjk->bik", U, Vt)))
    D = np.ones((X.shape[0], 3))
    D[:, 2] = d
    R = np.einsum("bji,bj,bkj->bik", Vt, D, U)  # V diag(d) U^T
    if scale_range is not None:
        Xc = X - mx[:, None]
        var = np.einsum("bm,bmi,bmi->b", w, Xc, Xc)
        S = np.linalg.svd(H, compute_uv=False)
        sc = np.clip((S[:, 0] + S[:, 1] + d * S[:, 2]) / np.maximum(var, 1e-300), *scale_range)
        R = R * sc[:, None, None]
    t = my - np.einsum("bij,bj->bi", R, mx)
    return R, t


def _rotvec_matrices(w: np.ndarray) -> np.ndarray:
    """``(B, 3, 3)`` rotations of the rotation vectors ``w (B, 3)`` (Rodrigues)."""
    th = np.linalg.norm(w, axis=1)
    k = w / np.maximum(th, 1e-300)[:, None]
    K = np.zeros((len(w), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    K = K - K.transpose(0, 2, 1)
    s, c = np.sin(th)[:, None, None], np.cos(th)[:, None, None]
    return np.eye(3)[None] + s * K + (1 - c) * (K @ K)


def _solve_spd(H: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Solve ``H x = g`` for a batch of small SPD systems ``H (B, n, n)``, ``g (B, n)``.

    Gaussian elimination without pivoting, vectorised over the batch (LAPACK's batched
    solve of thousands of 6x6 systems is dominated by per-matrix call overhead)."""
    A = H.copy()
    b = g.copy()
    n = A.shape[1]
    for k in range(n):
        piv = A[:, k, k]
        f = A[:, k + 1 :, k] / piv[:, None]
        A[:, k + 1 :, k:] -= f[:, :, None] * A[:, None, k, k:]
        b[:, k + 1 :] -= f * b[:, k : k + 1]
    x = np.empty_like(b)
    for k in range(n - 1, -1, -1):
        x[:, k] = (b[:, k] - np.einsum("bj,bj->b", A[:, k, k + 1 :], x[:, k + 1 :])) / A[:, k, k]
    return x


def _icp(
    P: np.ndarray,
    tree: cKDTree,
    R: np.ndarray,
    t: np.ndarray,
    n_iter: int,
    trim: float,
    scale_range: tuple[float, float] | None = None,
    normals: np.ndarray | None = None,
):
    """Trimmed ICP of ``P (m, 3)`` (one point set for all starts) or ``(B, m, 3)`` (one per start)
    from starts ``R (B, 3, 3)``, ``t (B, 3)``; returns R, t, residual (B,) (model units).

    With ``normals (n_w, 3)`` (unit normals of ``tree``'s points) each step is a linearised
    point-to-plane step (fast on smooth surfaces, where point-to-point ICP slides slowly);
    else a point-to-point Kabsch step, with a clipped uniform scale when ``scale_range``."""
    m = P.shape[-2]
    n_keep = max(int(trim * m), 3)
    res = np.full(R.shape[0], np.inf)
    for _ in range(n_iter):
        X = (P @ R.transpose(0, 2, 1) if P.ndim == 2 else np.einsum("bmj,bij->bmi", P, R)) + t[:, None]
        d, idx = tree.query(X.reshape(-1, 3), workers=-1)
        d = d.reshape(R.shape[0], m)
        Y = tree.data[idx].reshape(R.shape[0], m, 3)
        thr = np.partition(d, n_keep - 1, axis=1)[:, n_keep - 1 : n_keep]
        w = (d <= thr).astype(np.float64)
        res = (d * w).sum(1) / w.sum(1)
        if normals is None:
            R, t = _batched_kabsch(np.broadcast_to(P, X.shape), Y, w, scale_range)
            continue
        N = normals[idx].reshape(R.shape[0], m, 3)
        J = np.concatenate([np.cross(X, N), N], axis=2)  # (B, m, 6): d/d(omega, tau) of (X' - Y).N
        r = np.einsum("bmi,bmi->bm", Y - X, N)
        Jw = J * w[..., None]
        H = Jw.transpose(0, 2, 1) @ J
        # relative damping: a flat or line-like whole leaves some motions unconstrained (H singular)
        lam = 1e-9 * np.trace(H, axis1=1, axis2=2) / 6 + 1e-300
        H = H + lam[:, None, None] * np.eye(6)[None]
        g = np.einsum("bmi,bm->bi", Jw, r)
        x = _solve_spd(H, g)
        dR = _rotvec_matrices(x[:, :3])
        R_new = np.einsum("bij,bjk->bik", dR, R)
        t_new = np.einsum("bij,bj->bi", dR, t) + x[:, 3:]
        ok = np.isfinite(R_new).all(axis=(1, 2)) & np.isfinite(t_new).all(axis=1)
        R, t = np.where(ok[:, None, None], R_new, R), np.where(ok[:, None], t_new, t)  # a failed step keeps the start
    return R, t, res


def rigid_placements(
    part_vertices: np.ndarray,
    whole_vertices: np.ndarray,
    whole_sqrt_area: float,
    *,
    n_points: int = 64,
    n_points_fine: int = 500,
    n_positions: int = 24,
    n_keep: int = 8,
    trim: float = 0.8,
    iters: tuple[int, int] = (6, 25),
    scale_range: tuple[float, float] | None = (0.8, 1.25),
    whole_faces: np.ndarray | None = None,
    seed: int = 0,
) -> list[Placement]:
    """Best rigid placements of a part on a whole, best (lowest residual) first.

    ``part_vertices (n_p, 3)``, ``whole_vertices (n_w, 3)`` float, same units (a scan and a
    template of one body); ``whole_sqrt_area`` scales the returned residuals. Starts: the 60
    icosahedral rotations times the part's centroid at ``n_positions`` farthest-point samples
    of the whole, at the midpoints between those and the whole's centroid, and at the centroid. ``iters[0]`` ICP iterations on ``n_points``
    part samples from all starts, then ``iters[1]`` on ``n_points_fine`` from the ``n_keep``
    best (distinct) ones, there with a uniform scale clipped to ``scale_range`` (``None``:
    rigid). ``Placement.R`` is then ``scale * rotation``. ``whole_faces (m, 3)`` int: when
    given, the rotation/translation steps are point-to-plane (recommended). ``trim``: fraction of the closest pairs used each iteration (the
    part's boundary and noise are outliers).
    """
    P = np.asarray(part_vertices, dtype=np.float64)
    W = np.asarray(whole_vertices, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 3 or W.ndim != 2 or W.shape[1] != 3 or len(P) < 3 or len(W) < 3:
        raise NRPInputError(
            "rigid placement needs (n, 3) vertex arrays with at least 3 points each. "
            "Fix: pass the part's and the whole's vertices."
        )
    # work in the whole's units (centred, sqrt(area) = 1): the ICP steps stay well conditioned at any
    # scale (1e30 or 1e-30 coordinates); placements are mapped back: x -> s x' + o on both sides
    o, s = W.mean(0), float(whole_sqrt_area)
    if not (np.isfinite(s) and s > 0):
        s = float(np.ptp(W, axis=0).max()) or 1.0
    unit = _placements_unit(
        (P - o) / s,
        (W - o) / s,
        whole_faces=whole_faces,
        n_points=n_points,
        n_points_fine=n_points_fine,
        n_positions=n_positions,
        n_keep=n_keep,
        trim=trim,
        iters=iters,
        scale_range=scale_range,
        seed=seed,
    )
    return [Placement(pl.R, s * pl.t + o - pl.R @ o, pl.residual) for pl in unit]


def _placements_unit(
    P: np.ndarray,
    W: np.ndarray,
    *,
    whole_faces,
    n_points,
    n_points_fine,
    n_positions,
    n_keep,
    trim,
    iters,
    scale_range,
    seed,
) -> list[Placement]:
    """:func:`rigid_placements` on coordinates where the whole has sqrt(area) 1 (residuals in those units)."""
    whole_sqrt_area = 1.0
    c = P.mean(0)
    Pc = P - c
    s1 = farthest_point_samples(Pc, min(n_points, len(P)), seed=seed)
    s2 = farthest_point_samples(Pc, min(n_points_fine, len(P)), seed=seed)
    tree = cKDTree(W)
    normals = _vertex_normals(W, whole_faces) if whole_faces is not None else None
    Rg = Rotation.create_group("I").as_matrix()  # (60, 3, 3)
    fps = W[farthest_point_samples(W, n_positions, seed=seed)]
    pos = np.vstack([W.mean(0), fps, W.mean(0) + 0.5 * (fps - W.mean(0))])  # on and inside the whole
    R0 = np.repeat(Rg, len(pos), axis=0)
    t0 = np.tile(pos, (len(Rg), 1))
    R1, t1, r1 = _icp(Pc[s1], tree, R0, t0, iters[0], trim, normals=normals)
    order = np.argsort(r1)
    chosen: list[int] = []
    tol = 0.05 * whole_sqrt_area
    for i in order:  # distinct survivors: different translation or rotation
        if all(np.linalg.norm(t1[i] - t1[j]) > tol or np.linalg.norm(R1[i] - R1[j]) > 0.5 for j in chosen):
            chosen.append(int(i))
        if len(chosen) >= n_keep:
            break
    ch = np.array(chosen)
    R2, t2, r2 = _icp(Pc[s2], tree, R1[ch], t1[ch], iters[1], trim, normals=normals)
    if scale_range is not None:  # a few point-to-point steps with a clipped uniform scale
        R2, t2, r2 = _icp(Pc[s2], tree, R2, t2, 5, trim, scale_range)
    out = [Placement(R2[i], t2[i] - R2[i] @ c, float(r2[i]) / whole_sqrt_area) for i in range(len(ch))]
    return sorted(out, key=lambda p: p.residual)


def patch_refine(
    part_vertices: np.ndarray,
    whole_vertices: np.ndarray,
    placement: Placement,
    *,
    levels: tuple[int, ...] = (4, 12, 36),
    n_points: int = 80,
    n_iter: int = 8,
    trim: float = 0.8,
    tree: cKDTree | None = None,
    normals: np.ndarray | None = None,
    seed: int = 0,
) -> tuple[np.ndarray, float]:
    """Coarse-to-fine piecewise-rigid ICP from a global placement (articulated, non-rigid parts).

    Not used by :func:`~nrp_core.fmaps.partial.match_partial`: without a regulariser the
    patches of a well placed small part can drift away from it.

    The part is split into ``levels[i]`` patches (Voronoi cells of farthest-point centres) at
    each level; every patch starts from the transform of the patch of the previous level that
    holds its centre (level 0: ``placement``) and runs ``n_iter`` trimmed ICP iterations on
    ``n_points`` of its vertices, all patches batched. Each part vertex is finally moved by the
    transforms of its 3 nearest patch centres, blended with Gaussian weights. Returns the moved
    part ``(n_p, 3) float64`` (whole coordinates) and its trimmed mean distance to the whole
    (model units). ``normals (n_w, 3)``: unit normals of the whole's vertices (point-to-plane
    steps, see :func:`_icp`).
    """
    P = np.asarray(part_vertices, dtype=np.float64)
    tree = cKDTree(np.asarray(whole_vertices, dtype=np.float64)) if tree is None else tree
    rng = np.random.default_rng(seed)
    cen_prev = P.mean(0)[None]
    R_prev, t_prev = placement.R[None], placement.t[None]
    for K in levels:
        K = int(min(K, max(len(P) // 20, 1)))
        cen_idx = farthest_point_samples(P, K, seed=seed)
        cen = P[cen_idx]
        lab = cKDTree(cen).query(P)[1]
        parent = cKDTree(cen_prev).query(cen)[1]
        pts = np.empty((K, n_points, 3))
        for j in range(K):  # K <= ~50 patches: one index draw each
            members = np.flatnonzero(lab == j)
            pts[j] = P[rng.choice(members, n_points, replace=members.size < n_points)]
        R_prev, t_prev, _ = _icp(pts, tree, R_prev[parent].copy(), t_prev[parent].copy(), n_iter, trim, normals=normals)
        cen_prev = cen
    d, nn = cKDTree(cen_prev).query(P, k=min(3, len(cen_prev)))
    d, nn = d.reshape(len(P), -1), nn.reshape(len(P), -1)
    h = np.maximum(d[:, :1], 1e-12)
    w = np.exp(-0.5 * (d / h) ** 2)
    w /= w.sum(1, keepdims=True)
    X = np.einsum("nk,nki->ni", w, np.einsum("nj,nkij->nki", P, R_prev[nn]) + t_prev[nn])
    dist, _ = tree.query(X, workers=-1)
    n_keep = max(int(trim * len(P)), 1)
    return X, float(np.mean(np.partition(dist, n_keep - 1)[:n_keep]))


def rigid_candidate_maps(part, whole, *, n_keep: int = 8, refine: bool = False) -> list[dict]:
    """Pointwise maps of the best rigid placements of ``part`` (a :class:`Shape`) on ``whole``.

    Returns dicts ``{"T": (n_part,) int64 nearest whole vertex, "dist": (n_part,) float64
    distance to it / whole.sqrt_area, "residual": float, "scale": float}``, best residual
    first; ``refine`` adds :func:`patch_refine` (piecewise-rigid) before the nearest-vertex step.
    """
    Vp, Vw = part.vertices, whole.vertices
    tree = cKDTree(Vw)
    out = []
    for pl in rigid_placements(Vp, Vw, whole.sqrt_area, n_keep=n_keep, whole_faces=whole.faces):
        X = patch_refine(Vp, Vw, pl, tree=tree)[0] if refine else pl.apply(Vp)
        d, T = tree.query(X, workers=-1)
        out.append(
            {
                "T": T.astype(np.int64),
                "dist": d / whole.sqrt_area,
                "residual": pl.residual,
                "scale": float(np.cbrt(np.linalg.det(pl.R))),
            }
        )
    return out

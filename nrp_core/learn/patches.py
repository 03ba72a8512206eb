"""Geodesic-polar patch operators for the intrinsic convolution (IC) layer.

For every vertex ``i`` the vertices ``j`` within geodesic distance ``radius`` (graph
geodesics of :func:`nrp_core.geodesics.geodesic_discs`) get polar coordinates
``rho_ij`` (the geodesic distance) and ``theta_ij`` (the angle of ``v_j - v_i``
projected on the tangent plane at ``i``, in an arbitrary but fixed tangent frame: the IC
layer takes the maximum over all rotations, so the frame's origin does not matter).
Each ``(rho, theta)`` is spread bilinearly over ``n_rho x n_theta`` bins (radial bin
centres ``(r + 1/2) radius / n_rho``, angular bin ``t`` at ``2 pi t / n_theta``, angles
wrap), weighted by the vertex area of ``j``; the centre itself goes to every angular bin
of the first ring. Each bin row is then normalised to sum to 1 (empty bins stay zero).

Result: a CSR ``P`` of shape ``(n * n_rho * n_theta, n)`` float32, row
``(i * n_rho + r) * n_theta + t``; ``(P @ x).reshape(n, n_rho, n_theta, c)`` are the patches.
A frame rotated by ``2 pi / n_theta`` shifts every patch by one angular bin (tested).
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass

import numpy as np
import scipy.sparse as sp

from nrp_core.cache import DiskCache, as_disk_cache, content_key
from nrp_core.errors import NRPInputError
from nrp_core.geodesics.discs import geodesic_discs
from nrp_core.mesh.areas import vertex_areas
from nrp_core.mesh.shape import Shape

PATCH_VERSION = 1


@dataclass(frozen=True)
class PatchSpec:
    """``radius`` in units of sqrt(area); ``n_rho`` radial and ``n_theta`` angular bins."""

    radius: float = 0.06
    n_rho: int = 5
    n_theta: int = 8

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "PatchSpec":
        return cls(float(d["radius"]), int(d["n_rho"]), int(d["n_theta"]))


def tangent_frames(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two ``(n, 3)`` unit tangent axes per unit normal (deterministic, from the least-aligned world axis)."""
    nrm = np.asarray(normals, dtype=np.float64)
    ax = np.eye(3)[np.argmin(np.abs(nrm), axis=1)]
    e1 = ax - np.sum(ax * nrm, axis=1, keepdims=True) * nrm
    e1 /= np.maximum(np.linalg.norm(e1, axis=1, keepdims=True), 1e-300)
    return e1, np.cross(nrm, e1)


def polar_operator(
    n: int,
    rows: np.ndarray,
    cols: np.ndarray,
    rho: np.ndarray,
    theta: np.ndarray,
    weight: np.ndarray,
    spec: PatchSpec,
    radius: float,
) -> sp.csr_matrix:
    """The patch operator from polar coordinates of ``(centre rows, neighbour cols)`` pairs.

    ``rho`` in model units (< ``radius``), ``theta`` in radians, ``weight`` (n,) per-vertex
    area of the neighbour. Centres are added to every angular bin of ring 0.
    """
    R, T = spec.n_rho, spec.n_theta
    ctr = np.arange(n)
    rows = np.concatenate([rows, np.repeat(ctr, T)])
    cols = np.concatenate([cols, np.repeat(ctr, T)])
    rho = np.concatenate([rho, np.zeros(n * T)])
    theta = np.concatenate([theta, np.tile(2 * np.pi * np.arange(T) / T, n)])
    u = np.clip(rho / (radius / R) - 0.5, 0.0, R - 1.0)
    r0 = np.minimum(np.floor(u).astype(np.int64), R - 1)
    wr1 = u - r0
    r1 = np.minimum(r0 + 1, R - 1)
    a = np.mod(theta, 2 * np.pi) / (2 * np.pi / T)
    t0 = np.floor(a).astype(np.int64) % T
    wt1 = a - np.floor(a)
    t1 = (t0 + 1) % T
    w = weight[cols]
    out_r, out_c, out_w = [], [], []
    for rr, wr in ((r0, 1 - wr1), (r1, wr1)):
        for tt, wt in ((t0, 1 - wt1), (t1, wt1)):
            out_r.append((rows * R + rr) * T + tt)
            out_c.append(cols)
            out_w.append(w * wr * wt)
    P = sp.csr_matrix((np.concatenate(out_w), (np.concatenate(out_r), np.concatenate(out_c))), shape=(n * R * T, n))
    P.sum_duplicates()
    s = np.asarray(P.sum(axis=1)).ravel()
    P = sp.diags(np.divide(1.0, s, out=np.zeros_like(s), where=s > 0)) @ P
    P = P.tocsr()
    P.eliminate_zeros()
    return P.astype(np.float32)


def polar_coordinates(shape: Shape, radius: float, frame_angle: float = 0.0):
    """``(rows, cols, rho, theta)`` of every (centre, neighbour) pair within ``radius`` (model units).

    ``frame_angle`` rotates every tangent frame (radians) - a test hook for rotation equivariance.
    """
    D = geodesic_discs(shape, radius).to_csr().tocoo()
    rows, cols, rho = D.row.astype(np.int64), D.col.astype(np.int64), D.data.astype(np.float64)
    nrm = shape.vertex_normals
    e1, e2 = tangent_frames(nrm)
    d = shape.vertices[cols] - shape.vertices[rows]
    theta = np.arctan2(np.sum(d * e2[rows], axis=1), np.sum(d * e1[rows], axis=1)) - frame_angle
    return rows, cols, rho, theta


def patch_operator(
    shape: Shape,
    spec: PatchSpec = PatchSpec(),
    *,
    frame_angle: float = 0.0,
    cache: DiskCache | str | os.PathLike | bool | None = None,
) -> sp.csr_matrix:
    """The ``(n * n_rho * n_theta, n)`` float32 CSR patch operator of ``shape`` (disk-cached), see module doc."""
    if shape.is_point_cloud:
        raise NRPInputError(
            f"'{shape.name}' is a point cloud; geodesic patches need a triangle surface. "
            "Fix: reconstruct a surface first (e.g. Poisson reconstruction) and pass the mesh."
        )
    if not (spec.radius > 0 and spec.n_rho >= 1 and spec.n_theta >= 1):
        raise NRPInputError(f"bad patch spec {spec}. Fix: radius > 0 (units of sqrt(area)), n_rho >= 1, n_theta >= 1.")
    store = as_disk_cache(cache)
    key = content_key(
        "learn_patches",
        {"vertices": shape.vertices, "faces": shape.faces},
        {**spec.to_dict(), "frame_angle": float(frame_angle), "version": PATCH_VERSION},
    )

    def compute():
        r_abs = spec.radius * shape.sqrt_area
        rows, cols, rho, theta = polar_coordinates(shape, r_abs, frame_angle)
        P = polar_operator(shape.n_vertices, rows, cols, rho, theta, vertex_areas(shape), spec, r_abs)
        return {"data": P.data, "indices": P.indices, "indptr": P.indptr}

    a, _ = store.get_or_compute("learn_patches", key, compute, ("data", "indices", "indptr"))
    nr = shape.n_vertices * spec.n_rho * spec.n_theta
    if a["indptr"].shape != (nr + 1,):
        a = compute()
    return sp.csr_matrix((a["data"].astype(np.float32), a["indices"], a["indptr"]), shape=(nr, shape.n_vertices))

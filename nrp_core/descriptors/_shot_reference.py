"""Straightforward per-vertex, per-neighbour SHOT: the test oracle and benchmark baseline.

Slow on purpose (Python loops): it spells the definition out branch by branch so the
vectorised :func:`nrp_core.descriptors.shot.shot` can be checked against it. Same
inputs as ``shot`` with absolute radii and explicit unit normals; same histogram layout.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

LRF_MIN_POINTS = 5


def reference_lrf(points: np.ndarray, centre: np.ndarray, radius: float) -> np.ndarray | None:
    """LRF rows (x, y, z) ``(3, 3)`` from neighbours ``points`` ``(k, 3)`` (centre excluded), or None."""
    k = points.shape[0]
    if k < LRF_MIN_POINTS:
        return None
    m = np.zeros((3, 3))
    sw = 0.0
    for p in points:
        q = p - centre
        w = radius - math.sqrt(float(q @ q))
        m += w * np.outer(q, q)
        sw += w
    m /= sw
    _, evec = np.linalg.eigh(m)
    x = evec[:, 2].copy()
    z = evec[:, 0].copy()
    tol = 1e-9 * radius
    bal_x = bal_z = 0
    mx = mz = 0.0
    for p in points:
        q = p - centre
        w = radius - math.sqrt(float(q @ q))
        px, pz = float(q @ x), float(q @ z)
        bal_x += 1 if px > tol else (-1 if px < -tol else 0)
        bal_z += 1 if pz > tol else (-1 if pz < -tol else 0)
        mx += w * px
        mz += w * pz
    # a tie whose weighted moment is rounding noise too (flat patch): canonical sign,
    # the largest-magnitude component positive
    if bal_x < 0 or (bal_x == 0 and (x[np.argmax(np.abs(x))] < 0 if abs(mx) <= tol * sw else mx < 0)):
        x = -x
    if bal_z < 0 or (bal_z == 0 and (z[np.argmax(np.abs(z))] < 0 if abs(mz) <= tol * sw else mz < 0)):
        z = -z
    return np.stack([x, np.cross(z, x), z])


def reference_shot(
    vertices: np.ndarray,
    normals: np.ndarray,
    radius: float,
    indices=None,
    n_bins: int = 10,
    double_volumes: bool = True,
    lrf_radius: float | None = None,
    min_neighbors: int = 3,
) -> np.ndarray:
    """SHOT ``(c, L) float64`` with a Python loop per vertex and per neighbour."""
    v = np.asarray(vertices, dtype=np.float64)
    nrm = np.asarray(normals, dtype=np.float64)
    lrf_radius = radius if lrf_radius is None else lrf_radius
    idx = np.arange(len(v)) if indices is None else np.asarray(indices)
    n_sec = 8 if double_volumes else 4
    nb1 = n_bins + 1
    out = np.zeros((len(idx), n_sec * 4 * nb1))
    tree = cKDTree(v)
    span = 2 * math.pi / n_sec
    eps = 1e-9 * min(radius, lrf_radius)
    for row, c in enumerate(idx):
        centre = v[c]
        lrf_nb = [j for j in tree.query_ball_point(centre, lrf_radius) if np.linalg.norm(v[j] - centre) > eps]
        frame = reference_lrf(v[lrf_nb], centre, lrf_radius)
        nbrs = [j for j in tree.query_ball_point(centre, radius) if np.linalg.norm(v[j] - centre) > eps]
        if frame is None or len(nbrs) < max(min_neighbors, 1):
            continue
        desc = out[row]
        for j in nbrs:
            q = v[j] - centre
            d = math.sqrt(float(q @ q))
            x, y, z = (float(a) for a in frame @ q)
            cosv = min(1.0, max(-1.0, float(frame[2] @ nrm[j])))
            az = math.atan2(y, x)
            sector = min(n_sec - 1, int(math.floor((az + math.pi) / span)))
            shell = 1 if d > radius / 2 else 0
            upper = 1 if z > 0 else 0
            vol = sector * 4 + shell * 2 + upper
            bpos = (1.0 + cosv) * n_bins / 2
            b = min(n_bins, int(math.floor(bpos + 0.5)))
            base = vol * nb1
            own = 0.0
            # cosine
            t = bpos - b
            own += 1 - abs(t)
            if t > 0:
                desc[base + b + 1] += t
            elif t < 0:
                desc[base + b - 1] += -t
            # radial
            if shell:
                t = (d - 0.75 * radius) / (radius / 2)
                own += 1 - abs(t)
                if t < 0:
                    desc[base - 2 * nb1 + b] += -t
            else:
                t = (d - 0.25 * radius) / (radius / 2)
                own += 1 - abs(t)
                if t > 0:
                    desc[base + 2 * nb1 + b] += t
            # elevation
            incl = math.acos(min(1.0, max(-1.0, z / d)))
            if upper:
                t = (incl - math.pi / 4) / (math.pi / 2)
                own += 1 - abs(t)
                if t > 0:
                    desc[base - nb1 + b] += t
            else:
                t = (incl - 3 * math.pi / 4) / (math.pi / 2)
                own += 1 - abs(t)
                if t < 0:
                    desc[base + nb1 + b] += -t
            # azimuth
            if x != 0 or y != 0:
                t = (az - (-math.pi + span * (sector + 0.5))) / span
                t = max(-0.5, min(0.5, t))
                own += 1 - abs(t)
                other = (sector + (1 if t > 0 else -1)) % n_sec
                desc[(other * 4 + shell * 2 + upper) * nb1 + b] += abs(t)
            desc[base + b] += own
        nrm_d = np.linalg.norm(desc)
        if nrm_d > 0:
            desc /= nrm_d
    return out

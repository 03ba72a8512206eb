"""Optional numba accelerator for SHOT (same definition and layout as the numpy path).

Imported only when ``numba`` is installed (``pip install numba``); otherwise
:func:`available` is False and :mod:`nrp_core.descriptors.shot` uses numpy. The kernel
fuses neighbour search (a uniform grid of cell size R_max / 2, cells found by binary search
over sorted cell keys), LRF and histogram into one pass per centre, parallel over
centres. It computes in float64 throughout.
"""

from __future__ import annotations

import math

import numpy as np

try:  # pragma: no cover - depends on the environment
    import numba
    from numba import njit, prange

    _HAVE_NUMBA = True
except Exception:  # ImportError, or a numba broken by an incompatible numpy
    _HAVE_NUMBA = False


def available() -> bool:
    """True when numba is importable."""
    return _HAVE_NUMBA


class Grid:
    """Points bucketed in a uniform grid of cell size ``h = radius / cells_per_radius``.

    A query visits the cells within ``cells_per_radius`` cells whose box is within
    ``radius`` of the query point (2 cells per radius measured fastest).

    ``pts (n, 3) float64`` / ``nrm (n, 3) float64`` in sorted order, ``keys (k,) int64``
    unique occupied cell keys, ``starts (k + 1,) int64`` their ranges in the sorted order.
    """

    def __init__(self, vertices: np.ndarray, normals: np.ndarray, radius: float, cells_per_radius: int = 2):
        h = radius / cells_per_radius
        self.span = int(cells_per_radius)
        self.origin = vertices.min(axis=0) - 0.5 * h
        cell = np.floor((vertices - self.origin) / h).astype(np.int64)
        self.dims = cell.max(axis=0) + 2
        key = (cell[:, 0] * self.dims[1] + cell[:, 1]) * self.dims[2] + cell[:, 2]
        order = np.argsort(key, kind="stable")
        skey = key[order]
        self.keys, first = np.unique(skey, return_index=True)
        self.starts = np.append(first, len(skey)).astype(np.int64)
        self.pts = np.ascontiguousarray(vertices[order])
        self.nrm = np.ascontiguousarray(normals[order])
        self.h = float(h)


if _HAVE_NUMBA:  # pragma: no cover - compiled code is exercised by the tests when present

    @njit(cache=True, fastmath=False, nogil=True)
    def _eig_frame(cov):
        w, v = np.linalg.eigh(cov)
        return v

    @njit(cache=True, parallel=True, nogil=True)
    def _shot_kernel(
        centres, pts, nrm, keys, starts, origin, dims, h, span_c, r, r_lrf, min_d,
        n_bins, n_sectors, min_neighbors, out, support_out, lrf_out, frames_out,
    ):
        nb1 = n_bins + 1
        span = 2.0 * math.pi / n_sectors
        r_max = max(r, r_lrf)
        r2 = r_max * r_max
        quarter_pi = 0.25 * math.pi
        for row in prange(centres.shape[0]):
            px = centres[row, 0]
            py = centres[row, 1]
            pz = centres[row, 2]
            cx = int(math.floor((px - origin[0]) / h))
            cy = int(math.floor((py - origin[1]) / h))
            cz = int(math.floor((pz - origin[2]) / h))
            # candidate ranges: cells within `span_c` cells whose box is within r_max
            n_off = 2 * span_c + 1
            lo = np.empty(n_off * n_off * n_off, np.int64)
            hi = np.empty(n_off * n_off * n_off, np.int64)
            n_rng = 0
            cap = 0
            for ox in range(-span_c, span_c + 1):
                gx = cx + ox
                if gx < 0 or gx >= dims[0]:
                    continue
                bx = origin[0] + gx * h
                dx = max(0.0, bx - px, px - (bx + h))
                for oy in range(-span_c, span_c + 1):
                    gy = cy + oy
                    if gy < 0 or gy >= dims[1]:
                        continue
                    by = origin[1] + gy * h
                    dy = max(0.0, by - py, py - (by + h))
                    if dx * dx + dy * dy > r2:
                        continue
                    for oz in range(-span_c, span_c + 1):
                        gz = cz + oz
                        if gz < 0 or gz >= dims[2]:
                            continue
                        bz = origin[2] + gz * h
                        dz = max(0.0, bz - pz, pz - (bz + h))
                        if dx * dx + dy * dy + dz * dz > r2:
                            continue
                        key = (gx * dims[1] + gy) * dims[2] + gz
                        k = np.searchsorted(keys, key)
                        if k < keys.shape[0] and keys[k] == key:
                            lo[n_rng] = starts[k]
                            hi[n_rng] = starts[k + 1]
                            cap += starts[k + 1] - starts[k]
                            n_rng += 1
            nb = np.empty(cap, np.int64)
            qs = np.empty((cap, 3))
            ds = np.empty(cap)
            m = 0
            for t in range(n_rng):
                for j in range(lo[t], hi[t]):
                    qx = pts[j, 0] - px
                    qy = pts[j, 1] - py
                    qz = pts[j, 2] - pz
                    d2 = qx * qx + qy * qy + qz * qz
                    if d2 <= r2:
                        d = math.sqrt(d2)
                        if d > min_d:
                            nb[m] = j
                            qs[m, 0] = qx
                            qs[m, 1] = qy
                            qs[m, 2] = qz
                            ds[m] = d
                            m += 1
            # local reference frame
            cov = np.zeros((3, 3))
            sw = 0.0
            n_lrf = 0
            for t in range(m):
                if ds[t] <= r_lrf:
                    w = r_lrf - ds[t]
                    for a in range(3):
                        for b in range(3):
                            cov[a, b] += w * qs[t, a] * qs[t, b]
                    sw += w
                    n_lrf += 1
            n_sup = 0
            for t in range(m):
                if ds[t] <= r:
                    n_sup += 1
            support_out[row] = n_sup
            lrf_out[row] = n_lrf
            if n_lrf < 5 or n_sup < min_neighbors or n_sup == 0:
                continue
            for a in range(3):
                for b in range(3):
                    cov[a, b] /= sw
            ev = _eig_frame(cov)
            xx, xy, xz = ev[0, 2], ev[1, 2], ev[2, 2]
            zx, zy, zz = ev[0, 0], ev[1, 0], ev[2, 0]
            tol = 1e-9 * r_lrf
            bal_x = 0
            bal_z = 0
            mx = 0.0
            mz = 0.0
            for t in range(m):
                if ds[t] <= r_lrf:
                    w = r_lrf - ds[t]
                    px_ = qs[t, 0] * xx + qs[t, 1] * xy + qs[t, 2] * xz
                    pz_ = qs[t, 0] * zx + qs[t, 1] * zy + qs[t, 2] * zz
                    if px_ > tol:
                        bal_x += 1
                    elif px_ < -tol:
                        bal_x -= 1
                    if pz_ > tol:
                        bal_z += 1
                    elif pz_ < -tol:
                        bal_z -= 1
                    mx += w * px_
                    mz += w * pz_
            if bal_x < 0 or (bal_x == 0 and mx < 0):
                xx, xy, xz = -xx, -xy, -xz
            if bal_z < 0 or (bal_z == 0 and mz < 0):
                zx, zy, zz = -zx, -zy, -zz
            yx = zy * xz - zz * xy
            yy = zz * xx - zx * xz
            yz = zx * xy - zy * xx
            frames_out[row, 0] = xx
            frames_out[row, 1] = xy
            frames_out[row, 2] = xz
            frames_out[row, 3] = yx
            frames_out[row, 4] = yy
            frames_out[row, 5] = yz
            frames_out[row, 6] = zx
            frames_out[row, 7] = zy
            frames_out[row, 8] = zz
            desc = out[row]
            for t in range(m):
                d = ds[t]
                if d > r:
                    continue
                qx = qs[t, 0]
                qy = qs[t, 1]
                qz = qs[t, 2]
                lx = qx * xx + qy * xy + qz * xz
                ly = qx * yx + qy * yy + qz * yz
                lz = qx * zx + qy * zy + qz * zz
                j = nb[t]
                cosv = nrm[j, 0] * zx + nrm[j, 1] * zy + nrm[j, 2] * zz
                cosv = min(1.0, max(-1.0, cosv))
                # bins
                bpos = (1.0 + cosv) * 0.5 * n_bins
                b = int(math.floor(bpos + 0.5))
                b = min(max(b, 0), n_bins)
                shell = 1 if d > 0.5 * r else 0
                upper = 1 if lz > 0 else 0
                az = math.atan2(ly, lx)
                spos = (az + math.pi) / span
                sector = int(math.floor(spos))
                sector = min(max(sector, 0), n_sectors - 1)
                base = (sector * 4 + shell * 2 + upper) * nb1
                own = 0.0
                # cosine
                f = bpos - b
                own += 1.0 - abs(f)
                if f > 0:
                    desc[base + min(b + 1, n_bins)] += f
                elif f < 0:
                    desc[base + max(b - 1, 0)] -= f
                # radial
                if shell == 1:
                    tr = (d - 0.75 * r) * (2.0 / r)
                    own += 1.0 - abs(tr)
                    if tr < 0:
                        desc[base - 2 * nb1 + b] -= tr
                else:
                    tr = (d - 0.25 * r) * (2.0 / r)
                    own += 1.0 - abs(tr)
                    if tr > 0:
                        desc[base + 2 * nb1 + b] += tr
                # elevation
                incl = math.acos(min(1.0, max(-1.0, lz / d)))
                if upper == 1:
                    te = (incl - quarter_pi) / (0.5 * math.pi)
                    own += 1.0 - abs(te)
                    if te > 0:
                        desc[base - nb1 + b] += te
                else:
                    te = (incl - 3.0 * quarter_pi) / (0.5 * math.pi)
                    own += 1.0 - abs(te)
                    if te < 0:
                        desc[base + nb1 + b] -= te
                # azimuth
                if lx != 0.0 or ly != 0.0:
                    ta = spos - sector - 0.5
                    ta = min(0.5, max(-0.5, ta))
                    own += 1.0 - abs(ta)
                    other = (sector + (1 if ta > 0 else -1)) % n_sectors
                    desc[(other * 4 + shell * 2 + upper) * nb1 + b] += abs(ta)
                desc[base + b] += own
            s = 0.0
            for k in range(desc.shape[0]):
                s += desc[k] * desc[k]
            if s > 0:
                s = math.sqrt(s)
                for k in range(desc.shape[0]):
                    desc[k] /= s


def describe(grid: Grid, centres: np.ndarray, r: float, r_lrf: float, min_d: float, n_bins: int,
             n_sectors: int, min_neighbors: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Normalised SHOT rows for ``centres (c, 3) float64``.

    Returns ``(desc (c, L) float64, support (c,) int64, lrf_count (c,) int64,
    frames (c, 3, 3) float64)`` (frames: rows x, y, z; zero where no descriptor).
    """
    c = centres.shape[0]
    out = np.zeros((c, n_sectors * 4 * (n_bins + 1)))
    support = np.zeros(c, np.int64)
    lrf = np.zeros(c, np.int64)
    frames = np.zeros((c, 9))
    _shot_kernel(
        np.ascontiguousarray(centres, dtype=np.float64), grid.pts, grid.nrm, grid.keys, grid.starts,
        grid.origin, grid.dims.astype(np.int64), grid.h, grid.span, float(r), float(r_lrf), float(min_d),
        int(n_bins), int(n_sectors), int(min_neighbors), out, support, lrf, frames,
    )
    return out, support, lrf, frames.reshape(c, 3, 3)

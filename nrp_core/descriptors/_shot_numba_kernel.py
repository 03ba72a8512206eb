"""Numba kernels for SHOT (imported lazily by :mod:`._shot_numba`; needs numba).

One fused pass per centre, parallel over centres: grid neighbour search, LRF (same
sign rule as the numpy path), histogram with the same interpolation and layout as
:func:`nrp_core.descriptors._shot_kernel.histogram_from_pairs`, L2 normalisation.
float64 throughout. ``cache=True``: compiled once per install (~15-30 s), then loaded.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange


@njit(cache=True, fastmath=False, nogil=True)
def _eig_frame(cov):
    w, v = np.linalg.eigh(cov)
    return v


@njit(cache=True, parallel=True, nogil=True)
def shot_kernel(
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
            # cosine: the adjacent bin on the side it leans to
            f = bpos - b
            af = abs(f)
            cb = b + 1 if f > 0 else b - 1
            cb = min(max(cb, 0), n_bins)
            desc[base + cb] += af
            # radial: centre R/4 (inner) or 3R/4 (outer); share to the other shell
            sgn_r = 1 - 2 * shell
            tr = (d - (0.75 * r if shell == 1 else 0.25 * r)) * (2.0 / r)
            ar = abs(tr)
            desc[base + sgn_r * 2 * nb1 + b] += max(tr * sgn_r, 0.0)
            # elevation: centre 45 (upper) or 135 (lower) degrees from +z
            incl = math.acos(min(1.0, max(-1.0, lz / d)))
            sgn_e = 1 - 2 * upper
            te = (incl - (quarter_pi if upper == 1 else 3.0 * quarter_pi)) / (0.5 * math.pi)
            ae = abs(te)
            desc[base + sgn_e * nb1 + b] += max(-te * sgn_e, 0.0)
            # azimuth (periodic); nothing when the neighbour is on the z axis
            ta = min(0.5, max(-0.5, spos - sector - 0.5))
            aa = abs(ta)
            other = sector + 1 if ta > 0 else sector - 1
            other = 0 if other == n_sectors else (n_sectors - 1 if other < 0 else other)
            if lx != 0.0 or ly != 0.0:
                desc[(other * 4 + shell * 2 + upper) * nb1 + b] += aa
                own = 4.0 - af - ar - ae - aa
            else:
                own = 3.0 - af - ar - ae
            desc[base + b] += own
        s = 0.0
        for k in range(desc.shape[0]):
            s += desc[k] * desc[k]
        if s > 0:
            s = math.sqrt(s)
            for k in range(desc.shape[0]):
                desc[k] /= s



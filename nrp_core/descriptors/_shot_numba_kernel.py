"""Numba kernel for SHOT (imported lazily by :mod:`._shot_numba`; needs numba).

One fused pass per centre, parallel over centres (``prange``; threads set by the caller):

1. grid neighbour search (cells of the uniform grid within reach of the ball), the
   neighbours' offsets and distances compacted into per-centre scratch arrays without
   branches, then the LRF's weighted covariance in a vectorised loop;
2. the 3x3 ``eigh`` (LAPACK; a negligible share of the time);
3. the histogram entries of every neighbour in the *unflipped* eigenvector frame, in
   a loop LLVM vectorises (:func:`._shot_numba_bins.bin_pass`: own ``atan2``, no libm
   calls), which also yields the projections the sign rule needs;
4. the sign rule (x, z flips; ties and rounding-level ties as in
   :func:`nrp_core.descriptors._shot_kernel.local_frames_from_pairs`), then the scatter, then the L2 normalisation, written
   to the output through the bin permutation the flips induce. Flipping z mirrors the
   cosine bins (b -> n_bins - b), the elevation halves and the azimuth (sector
   s -> n_sectors - 1 - s); flipping x (hence y) turns the azimuth by pi
   (s -> s + n_sectors / 2). The radial, elevation and azimuth bin borders and the
   interpolation weights are symmetric under both, so this equals binning in the
   flipped frame (to rounding; a neighbour exactly on a border, e.g. local z == 0.0,
   may land on the other side, as rounding decides in any SHOT implementation).

Same definition, layout and sign rule as the numpy path; float64 throughout.
``cache=True``: compiled once per install, then loaded from numba's cache.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from nrp_core.descriptors._shot_numba_bins import bin_pass


@njit(cache=True, nogil=True)
def _eig_vectors(cov):
    """Eigenvectors (columns, ascending eigenvalues) of a symmetric ``(3, 3)`` matrix."""
    _, v = np.linalg.eigh(cov)
    return v


@njit(cache=True, nogil=True, error_model="numpy", fastmath={"reassoc", "nsz"})
def _lrf_moments(qxs, qys, qzs, ds, m, r_lrf, r):
    """Weighted covariance sums of the first ``m`` neighbours (``ds`` holds squared
    distances on entry, distances on return).

    Returns ``(c00, c01, c02, c11, c12, c22, sum of weights, LRF count, support
    count)`` with weights ``max(r_lrf - d, 0)``. ``reassoc`` lets LLVM vectorise the
    sums (a rounding-level change against the scalar loop fused into the search).
    """
    c00 = c01 = c02 = c11 = c12 = c22 = sw = 0.0
    n_lrf = 0
    n_sup = 0
    for t in range(m):
        d = math.sqrt(ds[t])
        ds[t] = d
        w = max(r_lrf - d, 0.0)
        wx = w * qxs[t]
        wy = w * qys[t]
        c00 += wx * qxs[t]
        c01 += wx * qys[t]
        c02 += wx * qzs[t]
        c11 += wy * qys[t]
        c12 += wy * qzs[t]
        c22 += w * qzs[t] * qzs[t]
        sw += w
        n_lrf += d <= r_lrf
        n_sup += d <= r
    return c00, c01, c02, c11, c12, c22, sw, n_lrf, n_sup


@njit(cache=True, nogil=True, inline="always")
def _canonical_flip(a, b, c):
    """True when the largest-magnitude component of ``(a, b, c)`` is negative."""
    if abs(a) >= abs(b) and abs(a) >= abs(c):
        return a < 0
    if abs(b) >= abs(c):
        return b < 0
    return c < 0


@njit(cache=True, nogil=True, error_model="numpy")
def _candidate_ranges(px, py, pz, keys, starts, origin, dims, h, span_c, r2, lo, hi):
    """Fill ``lo``/``hi`` with the point ranges of the occupied grid cells whose box is
    within ``sqrt(r2)`` of ``(px, py, pz)``; returns ``(n_ranges, total points)``."""
    cx = int(math.floor((px - origin[0]) / h))
    cy = int(math.floor((py - origin[1]) / h))
    cz = int(math.floor((pz - origin[2]) / h))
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
    return n_rng, cap


@njit(cache=True, parallel=True, nogil=True, error_model="numpy")
def shot_kernel(
    centres,
    pts,
    nrm,
    keys,
    starts,
    origin,
    dims,
    h,
    span_c,
    r,
    r_lrf,
    min_d,
    n_bins,
    n_sectors,
    min_neighbors,
    out,
    support_out,
    lrf_out,
):
    """Normalised SHOT rows of ``centres (c, 3)`` into ``out (c, L)`` (zero rows left as
    they are); ``support_out`` / ``lrf_out (c,) int64``: neighbours within ``r`` /
    ``r_lrf`` (centre excluded). ``pts``/``nrm (n, 3)`` grid-sorted points and unit
    normals, ``keys``/``starts`` the grid's occupied cells (see ``_shot_numba.Grid``)."""
    nb1 = n_bins + 1
    length = n_sectors * 4 * nb1
    half = n_sectors // 2
    r_max = max(r, r_lrf)
    r2 = r_max * r_max
    tol = 1e-9 * r_lrf
    n_off = 2 * span_c + 1
    for row in prange(centres.shape[0]):
        px = centres[row, 0]
        py = centres[row, 1]
        pz = centres[row, 2]
        lo = np.empty(n_off * n_off * n_off, np.int64)
        hi = np.empty(n_off * n_off * n_off, np.int64)
        n_rng, cap = _candidate_ranges(px, py, pz, keys, starts, origin, dims, h, span_c, r2, lo, hi)
        ibuf = np.empty((6, cap), np.int64)  # neighbour id, then five bin indices
        fbuf = np.empty((12, cap))  # qx qy qz d cos, five weights, lx lz
        nb = ibuf[0]
        qxs = fbuf[0]
        qys = fbuf[1]
        qzs = fbuf[2]
        ds = fbuf[3]
        # 1. neighbours, compacted without branches (ds holds d^2 until _lrf_moments)
        m = 0
        min_d2 = min_d * min_d
        for t in range(n_rng):
            for j in range(lo[t], hi[t]):
                qx = pts[j, 0] - px
                qy = pts[j, 1] - py
                qz = pts[j, 2] - pz
                d2 = qx * qx + qy * qy + qz * qz
                nb[m] = j
                qxs[m] = qx
                qys[m] = qy
                qzs[m] = qz
                ds[m] = d2
                m += (d2 <= r2) & (d2 > min_d2)
        c00, c01, c02, c11, c12, c22, sw, n_lrf, n_sup = _lrf_moments(qxs, qys, qzs, ds, m, r_lrf, r)
        support_out[row] = n_sup
        lrf_out[row] = n_lrf
        if n_lrf < 5 or n_sup < min_neighbors or n_sup == 0:
            continue
        # 2. frame (unflipped): x = largest, z = smallest eigenvector, y = z cross x
        cov = np.empty((3, 3))
        cov[0, 0] = c00 / sw
        cov[0, 1] = cov[1, 0] = c01 / sw
        cov[0, 2] = cov[2, 0] = c02 / sw
        cov[1, 1] = c11 / sw
        cov[1, 2] = cov[2, 1] = c12 / sw
        cov[2, 2] = c22 / sw
        ev = _eig_vectors(cov)
        frame = np.empty(9)
        xx, xy, xz = ev[0, 2], ev[1, 2], ev[2, 2]
        zx, zy, zz = ev[0, 0], ev[1, 0], ev[2, 0]
        frame[0], frame[1], frame[2] = xx, xy, xz
        frame[3], frame[4], frame[5] = zy * xz - zz * xy, zz * xx - zx * xz, zx * xy - zy * xx
        frame[6], frame[7], frame[8] = zx, zy, zz
        # 3. bins and weights of every neighbour (vectorised loop)
        cosa = fbuf[4]
        for t in range(m):
            j = nb[t]
            cosa[t] = nrm[j, 0] * zx + nrm[j, 1] * zy + nrm[j, 2] * zz
        lxs = fbuf[10]
        lzs = fbuf[11]
        bin_pass(
            qxs,
            qys,
            qzs,
            ds,
            cosa,
            m,
            frame,
            r,
            n_bins,
            n_sectors,
            ibuf[1],
            ibuf[2],
            ibuf[3],
            ibuf[4],
            ibuf[5],
            fbuf[5],
            fbuf[6],
            fbuf[7],
            fbuf[8],
            fbuf[9],
            lxs,
            lzs,
        )
        # 4. sign rule: more neighbours strictly on the negative side -> flip; on a tie
        # the weighted first moment decides
        bal_x = 0
        bal_z = 0
        for t in range(m):
            if ds[t] <= r_lrf:
                lx = lxs[t]
                lz = lzs[t]
                bal_x += (lx > tol) - (lx < -tol)
                bal_z += (lz > tol) - (lz < -tol)
        flip_x = bal_x < 0
        flip_z = bal_z < 0
        if bal_x == 0 or bal_z == 0:
            mx = 0.0
            mz = 0.0
            for t in range(m):
                if ds[t] <= r_lrf:
                    w = r_lrf - ds[t]
                    mx += w * lxs[t]
                    mz += w * lzs[t]
            # a moment at rounding level too (flat patch): canonical sign, the
            # largest-magnitude component positive (first on exact ties, as argmax)
            noise = tol * sw
            if bal_x == 0:
                flip_x = _canonical_flip(xx, xy, xz) if abs(mx) <= noise else mx < 0
            if bal_z == 0:
                flip_z = _canonical_flip(zx, zy, zz) if abs(mz) <= noise else mz < 0
        # scatter into two interleaved copies (consecutive neighbours often hit the
        # same bin: one copy would chain every add on the previous store)
        hist2 = np.zeros(2 * length)
        for k in range(5):
            ik = ibuf[k + 1]
            wk = fbuf[k + 5]
            for t in range(0, m - 1, 2):
                hist2[ik[t]] += wk[t]
                hist2[length + ik[t + 1]] += wk[t + 1]
            if m % 2 == 1:
                hist2[ik[m - 1]] += wk[m - 1]
        hist = hist2[:length] + hist2[length:]
        s = 0.0
        for k in range(length):
            s += hist[k] * hist[k]
        if s <= 0.0:
            continue
        inv = 1.0 / math.sqrt(s)
        desc = out[row]
        for sec in range(n_sectors):
            s2 = n_sectors - 1 - sec if flip_z else sec
            s2 = (s2 + half) % n_sectors if flip_x else s2
            for sh in range(2):
                for up in range(2):
                    u2 = 1 - up if flip_z else up
                    src = (sec * 4 + sh * 2 + up) * nb1
                    dst = (s2 * 4 + sh * 2 + u2) * nb1
                    for bb in range(nb1):
                        desc[dst + (n_bins - bb if flip_z else bb)] = hist[src + bb] * inv

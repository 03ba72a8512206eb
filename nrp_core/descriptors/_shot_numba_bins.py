"""Numba helpers for the SHOT kernel: a branch-free ``atan2`` and the per-neighbour bin pass.

Imported lazily by :mod:`._shot_numba_kernel` (needs numba). Both are written so that
LLVM vectorises the loop over neighbours (unlike a scalar loop calling libm ``atan2`` /
``acos``): no calls, no Python exceptions (``error_model='numpy'``), selects instead of branches,
and the scatter into the histogram is a separate loop (:mod:`._shot_numba_kernel`).
"""

from __future__ import annotations

import math

from numba import njit

# Cephes ``atan`` rational approximation on |t| <= 0.66, accurate to double-precision
# rounding (the tests compare it with numpy.arctan2).
_P0, _P1, _P2, _P3, _P4 = (
    -8.750608600031904122785e-1,
    -1.615753718733365076637e1,
    -7.500855792314704667340e1,
    -1.228866684490136173410e2,
    -6.485021904942025371773e1,
)
_Q0, _Q1, _Q2, _Q3, _Q4 = (
    2.485846490142306297962e1,
    1.650270098316988542046e2,
    4.328810604912902668951e2,
    4.853903996359136964868e2,
    1.945506571482613964425e2,
)
_PI = math.pi
_HALF_PI = 0.5 * math.pi
_QUARTER_PI = 0.25 * math.pi


@njit(inline="always", error_model="numpy", nogil=True, cache=True)
def atan2(y, x):
    """``atan2(y, x)`` in radians, (-pi, pi], float64, to ~4e-16; signed zeros as libm.

    Octant reduction to ``t = min/max`` in [0, 1], then ``t -> (t-1)/(t+1)`` above 0.66
    (plus pi/4), then the Cephes rational function: one division for the reduction,
    one for the rational function, no branches (selects).
    """
    ax = abs(x)
    ay = abs(y)
    mx = max(ax, ay)
    mn = min(ax, ay)
    big = mn > 0.66 * mx
    num = mn - mx if big else mn
    den = mn + mx if big else mx
    t = num / den if den > 0.0 else 0.0
    z = t * t
    p = (((_P0 * z + _P1) * z + _P2) * z + _P3) * z + _P4
    q = ((((z + _Q0) * z + _Q1) * z + _Q2) * z + _Q3) * z + _Q4
    a = t + t * (z * p / q)
    a = a + _QUARTER_PI if big else a
    a = _HALF_PI - a if ay > ax else a
    a = _PI - a if math.copysign(1.0, x) < 0.0 else a
    return math.copysign(a, y)


@njit(error_model="numpy", boundscheck=False, nogil=True, cache=True)
def bin_pass(qx_, qy_, qz_, ds, cosa, m, frame, r, n_bins, n_sectors, i0, i1, i2, i3, i4, w0, w1, w2, w3, w4, lxs, lzs):
    """Histogram entries of the first ``m`` neighbours of one centre, in a given frame.

    Inputs: neighbour offsets ``qx_, qy_, qz_ (>= m,) float64`` (model units), distances
    ``ds``, ``cosa`` = neighbour normal . frame z (not yet clipped), ``frame (9,)
    float64`` rows x, y, z of the frame used (the kernel passes the *unflipped*
    eigenvector frame and permutes bins afterwards), ``r`` support radius.

    Outputs (first ``m`` entries written): for each neighbour the five histogram
    entries it adds to, ``i0..i4 int64`` (own bin, then the cosine, radial, elevation
    and azimuth neighbour bins) with weights ``w0..w4 float64`` (zero where the
    neighbour is beyond ``r``, i.e. only in the LRF support, and zero azimuth share on
    the z axis), plus its local x and z coordinates ``lxs, lzs`` for the sign rule.
    Same interpolation as :func:`nrp_core.descriptors._shot_kernel.histogram_from_pairs`.
    """
    xx, xy, xz, yx, yy, yz, zx, zy, zz = (
        frame[0],
        frame[1],
        frame[2],
        frame[3],
        frame[4],
        frame[5],
        frame[6],
        frame[7],
        frame[8],
    )
    nb1 = n_bins + 1
    inv_span = n_sectors / (2.0 * _PI)
    half_r = 0.5 * r
    inv_half_pi = 1.0 / _HALF_PI
    top_sector = n_sectors - 1.0
    for t in range(m):
        qx = qx_[t]
        qy = qy_[t]
        qz = qz_[t]
        d = ds[t]
        lx = qx * xx + qy * xy + qz * xz
        ly = qx * yx + qy * yy + qz * yz
        lz = qx * zx + qy * zy + qz * zz
        lxs[t] = lx
        lzs[t] = lz
        cosv = min(1.0, max(-1.0, cosa[t]))
        bpos = (1.0 + cosv) * 0.5 * n_bins
        bf = min(max(math.floor(bpos + 0.5), 0.0), float(n_bins))
        b = int(bf)
        shell = d > half_r
        upper = lz > 0
        spos = (atan2(ly, lx) + _PI) * inv_span
        secf = min(max(math.floor(spos), 0.0), top_sector)
        sector = int(secf)
        base = (sector * 4 + 2 * shell + upper) * nb1
        # cosine: the adjacent bin on the side it leans to (clamped at the ends)
        f = bpos - bf
        af = abs(f)
        cb = min(max(b + (1 if f > 0 else -1), 0), n_bins)
        # radial: centres R/4 (inner) and 3R/4 (outer), share to the other shell
        tr = (d - (0.75 * r if shell else 0.25 * r)) * (2.0 / r)
        ar = abs(tr)
        # elevation: inclination from +z, centres 45 (upper) and 135 degrees (lower);
        # atan2(rho, z) = acos(z / d) for the unit frame
        rho = math.sqrt(lx * lx + ly * ly)
        te = atan2(rho, lz) * inv_half_pi - (0.5 if upper else 1.5)
        ae = abs(te)
        # azimuth: periodic, share to the neighbouring sector; none on the z axis
        ta = min(0.5, max(-0.5, spos - secf - 0.5))
        aa = abs(ta)
        other = sector + (1 if ta > 0 else -1)
        other = 0 if other == n_sectors else (n_sectors - 1 if other < 0 else other)
        has_az = rho > 0.0
        keep = d <= r
        own = 4.0 - af - ar - ae - aa if has_az else 3.0 - af - ar - ae
        i0[t] = base + b
        w0[t] = own if keep else 0.0
        i1[t] = base + cb
        w1[t] = af if keep else 0.0
        i2[t] = base + (-2 * nb1 if shell else 2 * nb1) + b
        w2[t] = max(-tr if shell else tr, 0.0) if keep else 0.0
        i3[t] = base + (-nb1 if upper else nb1) + b
        w3[t] = max(te if upper else -te, 0.0) if keep else 0.0
        i4[t] = (other * 4 + 2 * shell + upper) * nb1 + b
        w4[t] = aa if (keep and has_az) else 0.0

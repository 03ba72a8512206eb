"""Vectorised SHOT kernels on flat (centre, neighbour) pair arrays.

Private to :mod:`nrp_core.descriptors.shot`. Every function here works on one chunk
of centres: ``ii`` ``(p,) intp`` is the chunk-local centre of each pair (0..c-1),
``jj`` ``(p,) intp`` the neighbour's vertex index, ``dd`` ``(p,)`` their Euclidean
distance (model units). Pairs with the centre itself (distance 0) are never passed in.
Scatter is done with :func:`numpy.bincount` on flat bin ids (no Python loops, no
``np.add.at``).

Histogram layout (shared with the reference implementation): volume
``v = sector * 4 + shell * 2 + upper`` with ``sector`` in ``0..n_sectors-1`` counted
from azimuth -pi anticlockwise about the LRF z axis (``n_sectors`` = 8 with
``double_volumes`` else 4), ``shell`` = 1 outside R/2, ``upper`` = 1 where the local z
coordinate is > 0; descriptor entry ``v * (n_bins + 1) + b`` with cosine bin ``b`` in
``0..n_bins`` (``b = n_bins`` is cos = +1). This is the ordering of the original SHOT
implementation (Tombari et al. 2010).
"""

from __future__ import annotations

import numpy as np

#: Minimum neighbours (centre excluded) the LRF needs, as in the original SHOT code.
LRF_MIN_POINTS = 5

#: Neighbours with ``|q . axis| <= SIGN_TOL * R`` count on neither side in the sign
#: disambiguation, so that points lying in the plane of an axis (common on flat or
#: mirror-symmetric meshes) cannot make the result depend on the eigen-solver's sign.
SIGN_TOL = 1e-9

_HALF_PI = 0.5 * np.pi


def local_frames_from_pairs(
    ii: np.ndarray, q: np.ndarray, dd: np.ndarray, n_centres: int, radius: float
) -> tuple[np.ndarray, np.ndarray]:
    """SHOT local reference frames of ``n_centres`` centres.

    ``q`` ``(3, p) float64`` neighbour minus centre (rows x, y, z: one contiguous array
    per coordinate, which makes the gathers cheap), ``dd`` ``(p,)`` distances, all
    within ``radius`` (the LRF radius, model units). Weighted covariance
    ``sum_i w_i q_i q_i^T / sum_i w_i`` with ``w_i = radius - d_i``; x = eigenvector of the
    largest eigenvalue, z = of the smallest, each flipped when more neighbours have
    ``q . axis < 0`` than ``> 0`` (points within ``SIGN_TOL * radius`` of the plane count
    on neither side), and on a tie when ``sum_i w_i q_i . axis < 0``; when that moment
    is itself at rounding level (``|moment| <= SIGN_TOL * radius * sum_i w_i``, e.g. z
    on a flat patch) the axis is made canonical instead: its largest-magnitude
    component positive. y = z cross x. Without in-plane points and ties this is the
    original rule ("flip when fewer than half have q . axis >= 0"); the original leaves
    those cases to the eigen-solver's arbitrary sign.

    Returns ``frames (c, 3, 3) float64`` (rows x, y, z; zero rows where invalid) and
    ``counts (c,) int64`` (neighbours used per centre; a frame is valid when
    ``counts >= LRF_MIN_POINTS``).
    """
    c = n_centres
    qx, qy, qz = q
    counts = np.bincount(ii, minlength=c)
    w = radius - dd
    sw = np.bincount(ii, weights=w, minlength=c)
    cov = np.empty((c, 3, 3))
    for a, wa in enumerate((w * qx, w * qy, w * qz)):
        for b in range(a, 3):
            s = np.bincount(ii, weights=wa * q[b], minlength=c)
            cov[:, a, b] = s
            cov[:, b, a] = s
    valid = counts >= LRF_MIN_POINTS
    safe = np.where(sw > 0, sw, 1.0)
    cov /= safe[:, None, None]
    cov[~valid] = np.eye(3)  # keeps eigh well defined; these frames are zeroed below
    _, evec = np.linalg.eigh(cov)  # ascending eigenvalues, eigenvectors in columns
    x = evec[:, :, 2]
    z = evec[:, :, 0]
    tol = SIGN_TOL * radius
    flips = []
    for axis in (x, z):
        ax = np.ascontiguousarray(axis.T)
        proj = ax[0].take(ii) * qx
        proj += ax[1].take(ii) * qy
        proj += ax[2].take(ii) * qz
        # strictly positive minus strictly negative neighbours (in-plane ones are neutral)
        bal = np.bincount(ii, weights=(proj > tol).astype(np.int8) - (proj < -tol), minlength=c)
        # ties (symmetric neighbourhoods): the sign of the weighted first moment decides
        mom = np.bincount(ii, weights=w * proj, minlength=c)
        # ... and when that is rounding noise too (flat patch), a canonical sign
        noise = np.abs(mom) <= tol * sw
        canon = axis[np.arange(c), np.argmax(np.abs(axis), axis=1)] < 0
        flips.append((bal < 0) | ((bal == 0) & np.where(noise, canon, mom < 0)))
    x = np.where(flips[0][:, None], -x, x)
    z = np.where(flips[1][:, None], -z, z)
    y = np.cross(z, x)
    frames = np.stack([x, y, z], axis=1)
    frames[~valid] = 0.0
    return frames, counts


def histogram_from_pairs(
    ii: np.ndarray,
    local: np.ndarray,
    dd: np.ndarray,
    cosine: np.ndarray,
    n_centres: int,
    radius: float,
    n_bins: int,
    n_sectors: int,
) -> np.ndarray:
    """Un-normalised SHOT histograms ``(c, n_sectors * 4 * (n_bins + 1)) float64``.

    ``local`` ``(3, p)`` neighbour coordinates in the centre's LRF, ``dd`` ``(p,)``
    distances (<= ``radius``), ``cosine`` ``(p,)`` cos of the angle between the
    neighbour's normal and the centre's LRF z axis (in [-1, 1]); float64.

    Interpolation (as in the original SHOT code): each neighbour adds, for each of the
    four dimensions (cosine, radial, elevation, azimuth) separately, ``1 - |t|`` to its
    own bin and ``|t|`` to the adjacent bin on the side it leans towards, ``t`` being
    its offset from its own bin centre in bin widths (radial centres R/4 and 3R/4,
    elevation centres 45 and 135 degrees from +z, azimuth sector centres). Azimuth is
    periodic; beyond the outermost radial / elevation centres the share has no
    neighbouring bin and is dropped.

    Written for few passes over the pair arrays: bin indices are built as exact float64
    in one ``(5, p)`` buffer (own, cosine, radial, elevation and azimuth neighbour) and
    scattered with a single ``bincount``.
    """
    nb1 = n_bins + 1
    length = n_sectors * 4 * nb1
    p = ii.shape[0]
    xl, yl, zl = local
    idx = np.empty((5, p))
    wts = np.empty((5, p))
    own, c_idx, r_idx, e_idx, a_idx = idx
    w_own, w_cos, w_r, w_e, w_a = wts

    # cosine bins: n_bins + 1 bins centred at 0..n_bins (cos in [-1, 1] keeps step in range)
    bpos = cosine * (0.5 * n_bins)
    bpos += 0.5 * n_bins
    step = np.floor(bpos + 0.5)
    fcos = np.subtract(bpos, step, out=bpos)
    np.abs(fcos, out=w_cos)
    # own index (as float64, exact): row * L + (sector * 4 + shell * 2 + upper) * nb1 + step
    np.multiply(ii, float(length), out=own)
    own += step
    sgn_c = np.sign(fcos)

    # radial shells: split at R/2, centres R/4 and 3R/4
    shell = dd > 0.5 * radius
    s_r = 1.0 - 2.0 * shell  # +1 inner, -1 outer
    tr = dd * (2.0 / radius)
    tr -= np.where(shell, 1.5, 0.5)
    ar = np.abs(tr)
    tr *= s_r
    np.maximum(tr, 0.0, out=w_r)
    own += shell * (2.0 * nb1)

    # elevation: upper half z > 0, centres 45 / 135 degrees
    upper = zl > 0
    s_e = 1.0 - 2.0 * upper  # +1 lower, -1 upper
    te = zl / dd
    np.clip(te, -1.0, 1.0, out=te)
    np.arccos(te, out=te)
    te *= 1.0 / _HALF_PI
    te -= np.where(upper, 0.5, 1.5)
    ae = np.abs(te)
    te *= s_e
    np.negative(te, out=te)
    np.maximum(te, 0.0, out=w_e)
    own += upper * float(nb1)

    # azimuth sectors from -pi, periodic
    span = 2.0 * np.pi / n_sectors
    spos = np.arctan2(yl, xl)
    spos *= 1.0 / span
    spos += np.pi / span
    sector = np.floor(spos)
    np.minimum(sector, n_sectors - 1, out=sector)  # azimuth == +pi
    ta = np.subtract(spos, sector, out=spos)
    ta -= 0.5
    np.abs(ta, out=w_a)
    own += sector * (4.0 * nb1)
    # neighbouring sector: +1 when ta > 0 else -1, wrapping around
    dsec = np.where(ta > 0, 4.0 * nb1, -4.0 * nb1)
    dsec[(ta > 0) & (sector == n_sectors - 1)] = -4.0 * nb1 * (n_sectors - 1)
    dsec[(ta <= 0) & (sector == 0)] = 4.0 * nb1 * (n_sectors - 1)
    np.add(own, dsec, out=a_idx)

    np.add(own, sgn_c, out=c_idx)
    np.add(own, s_r * (2.0 * nb1), out=r_idx)
    np.add(own, s_e * float(nb1), out=e_idx)
    np.subtract(4.0, w_cos, out=w_own)
    w_own -= ar
    w_own -= ae
    w_own -= w_a
    noaz = (xl == 0) & (yl == 0)
    if noaz.any():  # on the z axis: no azimuth share at all
        w_own[noaz] -= 1.0 - w_a[noaz]
        w_a[noaz] = 0.0
    hist = np.bincount(idx.ravel().astype(np.intp), weights=wts.ravel(), minlength=n_centres * length)
    return hist.astype(np.float64, copy=False).reshape(n_centres, length)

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

    ``q`` ``(p, 3) float64`` neighbour minus centre, ``dd`` ``(p,)`` distances, all
    within ``radius`` (the LRF radius, model units). Weighted covariance
    ``sum_i w_i q_i q_i^T / sum_i w_i`` with ``w_i = radius - d_i``; x = eigenvector of the
    largest eigenvalue, z = of the smallest, each flipped when fewer than half of the
    neighbours have ``q . axis >= 0`` (up to ``SIGN_TOL * radius``), and on an exact tie
    when ``sum_i w_i q_i . axis < 0`` (the original code leaves ties to the eigen-solver's
    arbitrary sign); y = z cross x.

    Returns ``frames (c, 3, 3) float64`` (rows x, y, z; zero rows where invalid) and
    ``counts (c,) int64`` (neighbours used per centre; a frame is valid when
    ``counts >= LRF_MIN_POINTS``).
    """
    c = n_centres
    counts = np.bincount(ii, minlength=c)
    w = radius - dd
    sw = np.bincount(ii, weights=w, minlength=c)
    wq = q * w[:, None]
    cov = np.empty((c, 3, 3))
    for a in range(3):
        for b in range(a, 3):
            s = np.bincount(ii, weights=wq[:, a] * q[:, b], minlength=c)
            cov[:, a, b] = s
            cov[:, b, a] = s
    valid = counts >= LRF_MIN_POINTS
    safe = np.where(sw > 0, sw, 1.0)
    cov /= safe[:, None, None]
    cov[~valid] = np.eye(3)  # keeps eigh well defined; these frames are zeroed below
    _, evec = np.linalg.eigh(cov)  # ascending eigenvalues, eigenvectors in columns
    x = evec[:, :, 2]
    z = evec[:, :, 0]
    # sign disambiguation: majority of neighbours on the positive side
    tol = SIGN_TOL * radius
    px = np.einsum("pk,pk->p", q, x.take(ii, axis=0))
    pz = np.einsum("pk,pk->p", q, z.take(ii, axis=0))
    # strictly positive minus strictly negative neighbours (in-plane ones are neutral)
    bal_x = np.bincount(ii, weights=(px > tol).astype(np.int8) - (px < -tol), minlength=c)
    bal_z = np.bincount(ii, weights=(pz > tol).astype(np.int8) - (pz < -tol), minlength=c)
    # ties (symmetric neighbourhoods): the sign of the weighted first moment decides
    mx = np.bincount(ii, weights=w * px, minlength=c)
    mz = np.bincount(ii, weights=w * pz, minlength=c)
    flip_x = (bal_x < 0) | ((bal_x == 0) & (mx < 0))
    flip_z = (bal_z < 0) | ((bal_z == 0) & (mz < 0))
    x = np.where(flip_x[:, None], -x, x)
    z = np.where(flip_z[:, None], -z, z)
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

    ``local`` ``(p, 3)`` neighbour coordinates in the centre's LRF, ``dd`` ``(p,)``
    distances (< = ``radius``), ``cosine`` ``(p,)`` cos of the angle between the
    neighbour's normal and the centre's LRF z axis. Float32 or float64 inputs.

    Interpolation (as in the original SHOT code): each neighbour adds, for each of the
    four dimensions (cosine, radial, elevation, azimuth) separately, ``1 - |t|`` to its
    own bin and ``|t|`` to the adjacent bin on the side it leans towards, ``t`` being
    its offset from its own bin centre in bin widths (radial centres R/4 and 3R/4,
    elevation centres 45 and 135 degrees from +z, azimuth sector centres). Azimuth is
    periodic; beyond the outermost radial / elevation centres the share has no
    neighbouring bin and is dropped.
    """
    nb1 = n_bins + 1
    length = n_sectors * 4 * nb1
    ft = local.dtype.type
    xl = local[:, 0]
    yl = local[:, 1]
    zl = local[:, 2]

    # cosine bins (n_bins + 1 bins centred at 0..n_bins)
    bpos = (cosine + ft(1.0)) * ft(0.5 * n_bins)
    step = np.floor(bpos + ft(0.5))
    np.clip(step, 0, n_bins, out=step)
    fcos = bpos - step
    acos_w = np.abs(fcos)
    step_i = step.astype(np.intp)
    cos_nbr = np.clip(step_i + np.sign(fcos).astype(np.intp), 0, n_bins)

    # radial shells: split at R/2, centres R/4 and 3R/4
    shell = dd > ft(0.5 * radius)
    tr = (dd - np.where(shell, ft(0.75 * radius), ft(0.25 * radius))) * ft(2.0 / radius)
    ar = np.abs(tr)
    wr_nbr = np.where(shell, -tr, tr)  # > 0 when leaning towards the other shell
    np.maximum(wr_nbr, 0, out=wr_nbr)

    # elevation: upper half z > 0, centres 45 / 135 degrees
    upper = zl > 0
    incl = np.arccos(np.clip(zl / dd, -1.0, 1.0))
    te = (incl - np.where(upper, ft(0.25 * np.pi), ft(0.75 * np.pi))) * ft(1.0 / _HALF_PI)
    ae = np.abs(te)
    we_nbr = np.where(upper, te, -te)
    np.maximum(we_nbr, 0, out=we_nbr)

    # azimuth sectors from -pi, periodic
    span = 2.0 * np.pi / n_sectors
    az = np.arctan2(yl, xl)
    spos = (az + ft(np.pi)) * ft(1.0 / span)
    sector = np.floor(spos)
    np.clip(sector, 0, n_sectors - 1, out=sector)
    ta = spos - sector - ft(0.5)
    np.clip(ta, -0.5, 0.5, out=ta)
    aa = np.abs(ta)
    has_az = (xl != 0) | (yl != 0)
    sector_i = sector.astype(np.intp)
    sec_nbr = (sector_i + np.where(ta > 0, 1, -1)) % n_sectors

    shell_i = shell.astype(np.intp)
    upper_i = upper.astype(np.intp)
    row = ii * length
    vol = sector_i * 4 + shell_i * 2 + upper_i
    own = row + vol * nb1 + step_i
    w_own = (ft(4.0) - acos_w - ar - ae) - np.where(has_az, aa, ft(1.0))

    # other-shell, other-half and neighbouring-sector volumes, same cosine bin
    r_idx = own + (1 - 2 * shell_i) * (2 * nb1)
    e_idx = own + (1 - 2 * upper_i) * nb1
    a_idx = own + (sec_nbr - sector_i) * (4 * nb1)
    c_idx = own + (cos_nbr - step_i)
    w_az = np.where(has_az, aa, ft(0.0))

    idx = np.concatenate([own, c_idx, r_idx, e_idx, a_idx])
    wts = np.concatenate([w_own, acos_w, wr_nbr, we_nbr, w_az])
    hist = np.bincount(idx, weights=wts, minlength=n_centres * length)
    return hist.astype(np.float64, copy=False).reshape(n_centres, length)  # int64 when there are no pairs

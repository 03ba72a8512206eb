"""SHOT descriptors (Tombari, Salti, Di Stefano, ECCV 2010): vectorised numpy, optional numba.

Definition (``../shared/docs/field-notes.md`` (beside the checkout) section 1.3), with ``R`` the support
radius in model units:

- support: every vertex within Euclidean distance ``R`` of the centre, centre excluded
  (not geodesic: other sheets of the surface inside the ball count, missing geometry
  is missing);
- local reference frame (LRF) from the neighbours within ``R_lrf`` (default ``R``):
  weighted covariance with weights ``R_lrf - d``; x = eigenvector of the largest
  eigenvalue, z = of the smallest; x (z) flipped when fewer than half of the
  neighbours ``q`` have ``q . x >= 0`` (``q . z >= 0``); y = z cross x;
- 8 azimuth sectors x 2 elevation halves x 2 radial shells (split at R/2) = 32 volumes
  (16 with 4 sectors when ``double_volumes=False``), each a histogram of
  ``n_bins + 1`` bins of the cosine between the neighbour's normal and the LRF z axis;
- interpolation on cosine, radial (centres R/4, 3R/4), elevation and azimuth, as the
  original implementation does it (see :func:`_shot_kernel.histogram_from_pairs`).
  Note this is a *sum* of four linear interpolations, not a product: the own bin gets
  all four "own" shares, so a descriptor jumps when a neighbour crosses a bin border;
- the whole vector is L2-normalised; too few neighbours give a zero row.

Length ``n_sectors * 4 * (n_bins + 1)``: **352** for the defaults; layout
``(sector * 4 + shell * 2 + upper) * (n_bins + 1) + cos_bin`` as in the original code.

Deliberate differences from the C++ code in pyshot / NRP (``shot_descriptor.cpp``):
the cosine interpolation of the second-to-last bin goes to the last bin (the C++ code
wraps it to bin 0, i.e. cos = -1); the azimuth interpolation wraps over the 8 (4)
sectors (that copy wraps modulo 28 (12) volumes; PCL uses 32); in the sign rule,
neighbours within 1e-9 R of an axis plane count on neither side and an exact tie is
broken by the sign of the weighted first moment, or, when that moment is rounding
noise too (z on a flat patch), by making the axis's largest component positive (the
C++ result there depends on the eigen-solver's arbitrary sign); vertex normals are
area weighted (the C++ code sums unit face normals). A fully mirror-symmetric neighbourhood stays ambiguous (either
mirror image is a valid SHOT).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from nrp_core.descriptors import _shot_numba
from nrp_core.descriptors._shot_geometry import area_weighted_normals, ball_pairs, unit_rows
from nrp_core.descriptors._shot_kernel import LRF_MIN_POINTS, histogram_from_pairs, local_frames_from_pairs
from nrp_core.errors import NRPError, NRPInputError
from nrp_core.mesh.shape import Shape

__all__ = ["shot", "shot_local_frames", "shot_length", "ShotInfo"]

#: Target number of (centre, neighbour) pairs per chunk of the numpy path: bounds the
#: temporary memory (about 300 bytes per pair, so ~8 MB) whatever the mesh size, and
#: keeps the pair arrays cache-sized.
PAIRS_PER_CHUNK = 25_000


@dataclass
class ShotInfo:
    """What :func:`shot` did, for the caller to read (nothing is printed).

    ``radius`` / ``lrf_radius``: absolute radii used (model units);
    ``mean_neighbors``: mean support size over the computed rows;
    ``zero_rows``: ``(z,) int64`` output rows left at zero (too few neighbours);
    ``warnings``: human-readable messages (problem and fix), empty when all is well.
    """

    radius: float
    lrf_radius: float
    mean_neighbors: float = 0.0
    zero_rows: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    warnings: list[str] = field(default_factory=list)


def shot_length(n_bins: int = 10, double_volumes: bool = True) -> int:
    """Descriptor length: ``(8 if double_volumes else 4) * 4 * (n_bins + 1)``."""
    return (8 if double_volumes else 4) * 4 * (int(n_bins) + 1)


# ---------------------------------------------------------------------- inputs
def _geometry(shape_or_vertices, faces) -> tuple[np.ndarray, np.ndarray, str]:
    if isinstance(shape_or_vertices, Shape):
        if faces is not None:
            raise NRPInputError(
                "shot(): got a Shape and separate faces. Fix: pass either a Shape, or vertices and faces."
            )
        return shape_or_vertices.vertices, shape_or_vertices.faces, shape_or_vertices.name
    try:
        v = np.asarray(shape_or_vertices, dtype=np.float64)
    except (TypeError, ValueError):
        raise NRPInputError("shot(): vertices are not numbers. Fix: pass a Shape or an (n, 3) float array.") from None
    if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] == 0:
        raise NRPInputError(f"shot(): vertices have shape {v.shape}. Fix: pass an (n, 3) array of points (n >= 1).")
    if not np.isfinite(v).all():
        raise NRPInputError("shot(): some vertex coordinates are NaN or infinite. Fix: remove or repair those points.")
    if faces is None:
        f = np.zeros((0, 3), np.int64)
    else:
        f = np.asarray(faces)
        if f.ndim != 2 or f.shape[1] != 3 or (f.size and not np.issubdtype(f.dtype, np.integer)):
            raise NRPInputError(
                f"shot(): faces have shape {f.shape} / dtype {f.dtype}. Fix: pass (m, 3) integer triangles."
            )
        f = f.astype(np.int64)
        if f.size and (f.min() < 0 or f.max() >= v.shape[0]):
            raise NRPInputError(
                "shot(): face indices are out of range. Fix: faces must index rows of the vertex array."
            )
    return v, f, "points"


def _radii(v, f, radius, lrf_radius, units, name) -> tuple[float, float]:
    if lrf_radius is None:
        lrf_radius = radius
    for label, r in (("radius", radius), ("lrf_radius", lrf_radius)):
        if not np.isfinite(r) or r <= 0:
            raise NRPInputError(
                f"shot(): {label}={r} is not a positive number. Fix: pass e.g. radius=0.05 (x sqrt(area))."
            )
    if units == "absolute":
        return float(radius), float(lrf_radius)
    if units != "sqrt_area":
        raise NRPInputError(f"shot(): units={units!r} is unknown. Fix: use 'sqrt_area' (default) or 'absolute'.")
    if f.shape[0] == 0:
        raise NRPInputError(
            f"'{name}' is a point cloud (no faces), so radius={radius} x sqrt(area) is undefined. "
            "Fix: pass units='absolute' with the radius in model units, or pass the faces."
        )
    fa = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    s = float(np.sqrt(fa.sum()))
    if s <= 0:
        raise NRPInputError(f"'{name}' has zero surface area. Fix: pass a mesh with non-degenerate triangles.")
    return float(radius) * s, float(lrf_radius) * s


def _indices(indices, n) -> np.ndarray:
    if indices is None:
        return np.arange(n, dtype=np.intp)
    idx = np.asarray(indices)
    if idx.dtype == bool:
        if idx.shape != (n,):
            raise NRPInputError(
                f"shot(): boolean indices have shape {idx.shape}, expected ({n},). Fix: one flag per vertex."
            )
        return np.flatnonzero(idx).astype(np.intp)
    if idx.size and not np.issubdtype(idx.dtype, np.integer):
        raise NRPInputError("shot(): indices are not integers. Fix: pass vertex indices (int) or a boolean mask.")
    idx = idx.astype(np.intp).ravel()
    if idx.size and (idx.min() < 0 or idx.max() >= n):
        raise NRPInputError(f"shot(): indices out of range [0, {n}). Fix: pass vertex indices of this mesh.")
    return idx


def _chunk_len(tree: cKDTree, pts: np.ndarray, centres: np.ndarray, r: float, chunk_size) -> int:
    if chunk_size is not None:
        if int(chunk_size) < 1:
            raise NRPInputError(f"shot(): chunk_size={chunk_size}. Fix: pass a positive number of vertices per chunk.")
        return int(chunk_size)
    sample = centres[:: max(1, len(centres) // 256)]
    mean = float(tree.query_ball_point(pts[sample], r, return_length=True).mean())
    return int(np.clip(PAIRS_PER_CHUNK / (1.5 * mean + 1.0), 2, max(2, len(centres))))


# -------------------------------------------------------------------- frames
def _offsets(v_t: np.ndarray, cidx: np.ndarray, ii: np.ndarray, jj: np.ndarray) -> np.ndarray:
    """``(3, p)`` neighbour minus centre from ``v_t (3, n)`` (coordinate rows)."""
    q = np.empty((3, len(ii)))
    for k in range(3):
        np.subtract(v_t[k].take(jj), v_t[k].take(cidx).take(ii), out=q[k])
    return q


def _frames_chunk(tree, v, v_t, cidx, r_lrf, min_d):
    ii, jj, dd = ball_pairs(tree, v[cidx], r_lrf, min_d)
    return local_frames_from_pairs(ii, _offsets(v_t, cidx, ii, jj), dd, len(cidx), r_lrf)


def shot_local_frames(
    shape_or_vertices,
    faces=None,
    *,
    radius: float = 0.05,
    units: str = "sqrt_area",
    indices=None,
    chunk_size: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """SHOT local reference frames.

    Returns ``frames (c, 3, 3) float64`` (rows: unit x, y, z axes, right-handed) for the
    ``c`` requested vertices, and ``valid (c,) bool`` (False where fewer than 5
    neighbours lie within the radius: that frame is all zeros). ``radius`` as in
    :func:`shot` (its ``lrf_radius``).
    """
    v, f, name = _geometry(shape_or_vertices, faces)
    r, _ = _radii(v, f, radius, None, units, name)
    cidx = _indices(indices, v.shape[0])
    tree = cKDTree(v)
    step = _chunk_len(tree, v, cidx, r, chunk_size) if len(cidx) else 1
    frames = np.zeros((len(cidx), 3, 3))
    counts = np.zeros(len(cidx), np.int64)
    v_t = np.ascontiguousarray(v.T)
    for s in range(0, len(cidx), step):
        frames[s : s + step], counts[s : s + step] = _frames_chunk(tree, v, v_t, cidx[s : s + step], r, 1e-9 * r)
    return frames, counts >= LRF_MIN_POINTS


# ---------------------------------------------------------------- descriptor
def shot(
    shape_or_vertices,
    faces=None,
    *,
    radius: float = 0.05,
    n_bins: int = 10,
    double_volumes: bool = True,
    normals: np.ndarray | None = None,
    lrf_radius: float | None = None,
    min_neighbors: int = 3,
    indices=None,
    units: str = "sqrt_area",
    chunk_size: int | None = None,
    dtype=np.float64,
    return_info: bool = False,
    progress: Callable[[float], None] | None = None,
    backend: str = "auto",
    threads: int | None = None,
):
    """SHOT descriptors ``(c, 352)`` (default) of the requested vertices.

    Parameters
    ----------
    shape_or_vertices:
        a :class:`~nrp_core.mesh.Shape` (rows refer to its internal vertices), or an
        ``(n, 3)`` float array of points (used as given, no repair) with optional
        ``faces`` ``(m, 3)`` int.
    radius:
        support radius; in units of ``sqrt(total area)`` (``units='sqrt_area'``,
        default 0.05) or model units (``units='absolute'``, needed for point clouds).
    n_bins, double_volumes:
        ``n_bins + 1`` cosine bins per volume; 32 volumes (8 sectors) or 16 (4 sectors).
    normals:
        optional ``(n, 3)`` per-vertex normals (normalised here). Default: area-weighted
        face normals; for a point cloud without normals, the LRF z axes.
    lrf_radius:
        radius of the LRF support (same units as ``radius``; default ``radius``).
    min_neighbors:
        a vertex with fewer support neighbours (centre excluded), or with fewer than 5
        LRF neighbours, gets a zero row; the count is reported in ``ShotInfo``.
    indices:
        ``(c,)`` vertex indices (or an ``(n,)`` bool mask) to describe; default all.
        Neighbours are always taken from the whole mesh.
    chunk_size:
        centres per chunk; default: numpy keeps each chunk near ``PAIRS_PER_CHUNK``
        pairs (~8 MB of temporaries at any mesh size), numba launches
        ``NUMBA_CENTRES_PER_LAUNCH`` centres at a time (progress is reported per chunk).
    dtype:
        output dtype, ``np.float64`` (default) or ``np.float32`` (half the memory; the
        computation is float64 either way).
    return_info:
        also return a :class:`ShotInfo` (zero rows, warnings, radii used).
    progress:
        called with the fraction done (0..1] after each chunk; may raise
        :class:`~nrp_core.errors.NRPCancelled` to stop.
    backend:
        ``'numpy'`` (always available), ``'numba'`` (needs ``pip install numba``; faster
        per core and multi-threaded, see ``threads``; the first call after install
        compiles the kernel, later processes load numba's cache) or ``'auto'`` (numba
        when importable). Timings: ``docs/benchmarks.md`` (``benchmarks/bench_shot.py``).
        Both compute in float64 and agree to ~1e-12, except rows with a neighbour
        exactly on a bin border or a mirror-symmetric neighbourhood (sign tie), where
        rounding decides (as it does in any SHOT implementation).
    threads:
        numba backend only: threads for the kernel (``1`` = serial). Default ``None``:
        numba's setting, i.e. every core (or ``NUMBA_NUM_THREADS`` when set); values
        above ``NUMBA_NUM_THREADS`` are capped to it. The rows do not depend on it.
        The numpy backend is single-threaded and ignores it.

    Returns
    -------
    ``(c, L)`` array, rows L2-normalised (or all zero), ``L = shot_length(n_bins,
    double_volumes)``; with ``return_info`` a tuple ``(descriptors, ShotInfo)``.
    """
    v, f, name = _geometry(shape_or_vertices, faces)
    n = v.shape[0]
    if int(n_bins) < 1:
        raise NRPInputError(f"shot(): n_bins={n_bins}. Fix: pass n_bins >= 1 (10 is standard).")
    n_bins = int(n_bins)
    n_sectors = 8 if double_volumes else 4
    length = shot_length(n_bins, double_volumes)
    r, r_lrf = _radii(v, f, radius, lrf_radius, units, name)
    cidx = _indices(indices, n)
    min_d = 1e-9 * min(r, r_lrf)
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1):
        raise NRPInputError(
            f"shot(): threads={threads!r}. Fix: pass a positive number of threads, or None for all cores."
        )

    if normals is not None:
        nrm = np.asarray(normals, dtype=np.float64)
        if nrm.shape != (n, 3) or not np.isfinite(nrm).all():
            raise NRPInputError(
                f"shot(): normals have shape {nrm.shape} (or non-finite values); expected ({n}, 3). Fix: one finite normal per vertex."
            )
        nrm = unit_rows(nrm)
    elif f.shape[0]:
        nrm = area_weighted_normals(v, f)
    else:
        frames_all, _ = shot_local_frames(v, radius=r_lrf, units="absolute", chunk_size=chunk_size)
        nrm = frames_all[:, 2, :].copy()

    if backend not in ("auto", "numpy", "numba"):
        raise NRPInputError(f"shot(): backend={backend!r} is unknown. Fix: use 'auto', 'numpy' or 'numba'.")
    if backend == "numba" and not _shot_numba.available():
        raise NRPInputError(
            "shot(): backend='numba' but numba is not installed. Fix: pip install numba, or use backend='numpy'."
        )
    use_numba = backend == "numba" or (backend == "auto" and _shot_numba.available())

    out = np.zeros((len(cidx), length), dtype=dtype)
    info = ShotInfo(radius=r, lrf_radius=r_lrf)
    if len(cidx) == 0:
        return (out, info) if return_info else out
    args = (v, nrm, cidx, r, r_lrf, min_d, n_bins, n_sectors, min_neighbors, chunk_size, progress, out)
    if use_numba:
        try:
            zero_mask, few_lrf, support_total = _run_numba(*args, threads=threads)
        except Exception as exc:  # a broken numba install must not break 'auto'
            if backend == "numba" or isinstance(exc, NRPError):
                raise
            info.warnings.append(
                f"shot(): the numba kernel failed ({type(exc).__name__}: {exc}); used numpy instead. Fix: pip install -U numba, or pass backend='numpy'."
            )
            zero_mask, few_lrf, support_total = _run_numpy(*args)
    else:
        zero_mask, few_lrf, support_total = _run_numpy(*args)

    info.mean_neighbors = support_total / len(cidx)
    info.zero_rows = np.flatnonzero(zero_mask).astype(np.int64)
    if info.zero_rows.size:
        info.warnings.append(
            f"shot(): {info.zero_rows.size} of {len(cidx)} vertices of '{name}' have fewer than "
            f"{max(min_neighbors, 1)} neighbours (or {LRF_MIN_POINTS} for the local frame, {few_lrf} of them) within "
            f"R={r:.4g}; their descriptors are zero. Fix: increase radius, or remove isolated vertices and tiny pieces."
        )
    return (out, info) if return_info else out


#: Centres per numba launch when ``chunk_size`` is not given: bounds the temporary
#: output (~23 MB at 352-d) and sets the progress granularity.
NUMBA_CENTRES_PER_LAUNCH = 8192


def _run_numba(
    v, nrm, cidx, r, r_lrf, min_d, n_bins, n_sectors, min_neighbors, chunk_size, progress, out, threads=None
):
    """Fill ``out`` with the numba kernel; returns ``(zero_mask, few_lrf, support_total)``."""
    r_max = max(r, r_lrf)
    zero_mask = np.zeros(len(cidx), bool)
    few_lrf = support_total = 0
    grid = _shot_numba.Grid(v, nrm, r_max)
    # centres in grid order (cache locality), results scattered back
    cell = np.floor((v[cidx] - grid.origin) / grid.h).astype(np.int64)
    order = np.argsort(cell @ np.array([grid.dims[1] * grid.dims[2], grid.dims[2], 1]), kind="stable")
    if chunk_size is not None and int(chunk_size) < 1:
        raise NRPInputError(f"shot(): chunk_size={chunk_size}. Fix: pass a positive number of vertices per chunk.")
    step = int(chunk_size or NUMBA_CENTRES_PER_LAUNCH)
    for s in range(0, len(cidx), step):
        rows = order[s : s + step]
        hist, support, lrf_count = _shot_numba.describe(
            grid, v[cidx[rows]], r, r_lrf, min_d, n_bins, n_sectors, min_neighbors, threads
        )
        out[rows] = hist
        zero_mask[rows] = ~hist.any(axis=1)
        few_lrf += int((lrf_count < LRF_MIN_POINTS).sum())
        support_total += int(support.sum())
        if progress is not None:
            progress(min(1.0, (s + len(rows)) / len(cidx)))
    return zero_mask, few_lrf, support_total


def _run_numpy(v, nrm, cidx, r, r_lrf, min_d, n_bins, n_sectors, min_neighbors, chunk_size, progress, out):
    """Fill ``out`` chunk by chunk with numpy; returns ``(zero_mask, few_lrf, support_total)``."""
    tree = cKDTree(v)
    zero_mask = np.zeros(len(cidx), bool)
    few_lrf = support_total = 0
    v_t, n_t = np.ascontiguousarray(v.T), np.ascontiguousarray(nrm.T)
    step = _chunk_len(tree, v, cidx, max(r, r_lrf), chunk_size)
    for s in range(0, len(cidx), step):
        c_chunk = cidx[s : s + step]
        hist, ok_lrf, support = _describe_chunk(
            tree, v, nrm, c_chunk, r, r_lrf, min_d, n_bins, n_sectors, min_neighbors, v_t, n_t
        )
        norm = np.sqrt(np.einsum("ij,ij->i", hist, hist))
        good = norm > 0
        hist[good] /= norm[good, None]
        out[s : s + step] = hist
        zero_mask[s : s + step] = ~good
        few_lrf += int((~ok_lrf).sum())
        support_total += int(support.sum())
        if progress is not None:
            progress(min(1.0, (s + len(c_chunk)) / len(cidx)))
    return zero_mask, few_lrf, support_total


def _describe_chunk(tree, v, nrm, cidx, r, r_lrf, min_d, n_bins, n_sectors, min_neighbors, v_t=None, n_t=None):
    """Histograms of one chunk: ``(hist (c, L) float64, lrf_ok (c,) bool, support (c,) int64)``.

    ``v_t`` / ``n_t``: ``(3, n)`` contiguous transposes of vertices / normals (computed
    here when not given).
    """
    c = len(cidx)
    v_t = np.ascontiguousarray(v.T) if v_t is None else v_t
    n_t = np.ascontiguousarray(nrm.T) if n_t is None else n_t
    ii, jj, dd = ball_pairs(tree, v[cidx], max(r, r_lrf), min_d)
    q = _offsets(v_t, cidx, ii, jj)
    if r_lrf < r:
        m = dd <= r_lrf
        frames, lrf_counts = local_frames_from_pairs(ii[m], q[:, m], dd[m], c, r_lrf)
    else:
        frames, lrf_counts = local_frames_from_pairs(ii, q, dd, c, r_lrf)
    if r_lrf > r:
        m = dd <= r
        ii, jj, dd, q = ii[m], jj[m], dd[m], q[:, m]
    support = np.bincount(ii, minlength=c)
    lrf_ok = lrf_counts >= LRF_MIN_POINTS
    centre_ok = lrf_ok & (support >= min_neighbors) & (support > 0)
    if not centre_ok.all():
        m = centre_ok[ii]
        ii, jj, dd, q = ii[m], jj[m], dd[m], q[:, m]
    # float64 throughout: SHOT's interpolation is discontinuous at bin borders (the own
    # bin also gets the other dimensions' shares), so float32 rounding would move
    # neighbours across borders and change rows visibly.
    f_t = np.ascontiguousarray(frames.reshape(c, 9).T)  # (9, c): x0 x1 x2 y0 .. z2
    g = [f_t[k].take(ii) for k in range(9)]
    local = np.empty((3, len(ii)))
    for k in range(3):
        np.multiply(g[3 * k], q[0], out=local[k])
        local[k] += g[3 * k + 1] * q[1]
        local[k] += g[3 * k + 2] * q[2]
    cosine = n_t[0].take(jj) * g[6]
    cosine += n_t[1].take(jj) * g[7]
    cosine += n_t[2].take(jj) * g[8]
    np.clip(cosine, -1.0, 1.0, out=cosine)
    return histogram_from_pairs(ii, local, dd, cosine, c, r, n_bins, n_sectors), lrf_ok, support

"""Optional numba accelerator for SHOT (same definition and layout as the numpy path).

The compiled kernel lives in :mod:`._shot_numba_kernel`, imported on first use (so
importing nrp stays fast); when ``numba`` is not installed :func:`available` is False
and :mod:`nrp_core.descriptors.shot` uses numpy. The kernel fuses neighbour search (a
uniform grid of cell size R_max / 2, cells found by binary search over sorted cell
keys), LRF and histogram into one pass per centre, parallel over centres, in float64.

Threads: :func:`describe` runs on ``threads`` threads (default: numba's current
setting, i.e. all cores or ``NUMBA_NUM_THREADS``; capped at ``NUMBA_NUM_THREADS``),
set with :func:`numba.set_num_threads` for that launch only and restored after.
Centres are handed to threads in chunks of :data:`CHUNK_CENTRES` (dynamic, so dense
and sparse regions of a mesh balance across threads).
"""

from __future__ import annotations

import importlib.util
import threading

import numpy as np

#: numba's default "workqueue" threading layer aborts the process when two Python
#: threads launch parallel kernels at once (e.g. a Blender background job and a batch
#: worker), so launches are serialised. The kernel itself uses all cores.
_LAUNCH_LOCK = threading.Lock()

#: Centres per work item handed to a thread (numba ``parallel_chunksize``): small
#: enough to balance dense and sparse regions, large enough to keep neighbouring
#: centres (grid-sorted) on one thread's cache.
CHUNK_CENTRES = 16


def max_threads() -> int:
    """Most threads the kernel can use: ``NUMBA_NUM_THREADS`` (default: CPU count)."""
    import numba

    return int(numba.config.NUMBA_NUM_THREADS)


def available() -> bool:
    """True when numba is installed (checked without importing it)."""
    try:
        return importlib.util.find_spec("numba") is not None
    except (ImportError, ValueError):  # e.g. sys.modules["numba"] set to None
        return False


class Grid:
    """Points bucketed in a uniform grid of cell size ``h = radius / cells_per_radius``.

    A query visits the cells within ``cells_per_radius`` cells whose box is within
    ``radius`` of the query point (default 2 cells per radius).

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


def describe(
    grid: Grid,
    centres: np.ndarray,
    r: float,
    r_lrf: float,
    min_d: float,
    n_bins: int,
    n_sectors: int,
    min_neighbors: int,
    threads: int | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Normalised SHOT rows for ``centres (c, 3) float64``.

    Returns ``(desc (c, L) float64, support (c,) int64, lrf_count (c,) int64)``.
    ``threads``: threads for this launch (``None``: numba's current setting); at most
    :func:`max_threads` (larger values are capped), validated by the caller.
    """
    import numba

    from nrp_core.descriptors._shot_numba_kernel import shot_kernel

    c = centres.shape[0]
    out = np.zeros((c, n_sectors * 4 * (n_bins + 1)))
    support = np.zeros(c, np.int64)
    lrf = np.zeros(c, np.int64)
    with _LAUNCH_LOCK:
        before = numba.get_num_threads()
        numba.set_num_threads(before if threads is None else max(1, min(int(threads), max_threads())))
        try:
            with numba.parallel_chunksize(CHUNK_CENTRES):
                shot_kernel(
                    np.ascontiguousarray(centres, dtype=np.float64),
                    grid.pts,
                    grid.nrm,
                    grid.keys,
                    grid.starts,
                    grid.origin,
                    grid.dims.astype(np.int64),
                    grid.h,
                    grid.span,
                    float(r),
                    float(r_lrf),
                    float(min_d),
                    int(n_bins),
                    int(n_sectors),
                    int(min_neighbors),
                    out,
                    support,
                    lrf,
                )
        finally:
            numba.set_num_threads(before)
    return out, support, lrf

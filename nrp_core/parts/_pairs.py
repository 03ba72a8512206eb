"""Candidate pairs of K (Eqn 3) that pass the Euclidean pre-test, as a compiled loop.

Used by :func:`nrp_core.parts.consistency.consistency_matrix` when numba is importable
(the numpy path there gives the same pairs, with more temporary memory).
"""

from __future__ import annotations

import numpy as np


def _count_py(ii, jj, start, count, perm, ct, xyz, r2):
    total = 0
    for p in range(ii.shape[0]):
        si, ci = start[ii[p]], count[ii[p]]
        sj, cj = start[jj[p]], count[jj[p]]
        for x in range(ci):
            tu = ct[perm[si + x]]
            for y in range(cj):
                tv = ct[perm[sj + y]]
                if tu == tv:
                    continue
                d = (xyz[tu, 0] - xyz[tv, 0]) ** 2 + (xyz[tu, 1] - xyz[tv, 1]) ** 2 + (xyz[tu, 2] - xyz[tv, 2]) ** 2
                if d <= r2:
                    total += 1
    return total


def _fill_py(ii, jj, start, count, perm, ct, xyz, r2, out_a, out_b, out_p):
    k = 0
    for p in range(ii.shape[0]):
        si, ci = start[ii[p]], count[ii[p]]
        sj, cj = start[jj[p]], count[jj[p]]
        for x in range(ci):
            a = perm[si + x]
            tu = ct[a]
            for y in range(cj):
                b = perm[sj + y]
                tv = ct[b]
                if tu == tv:
                    continue
                d = (xyz[tu, 0] - xyz[tv, 0]) ** 2 + (xyz[tu, 1] - xyz[tv, 1]) ** 2 + (xyz[tu, 2] - xyz[tv, 2]) ** 2
                if d <= r2:
                    out_a[k] = a
                    out_b[k] = b
                    out_p[k] = p
                    k += 1
    return k


def euclidean_pairs(ii, jj, start, count, perm, ct, xyz, r2):
    """``(a, b, p)`` int64 arrays; ``None`` when numba is unavailable."""
    if _count is None:
        return None
    args = (
        ii.astype(np.int64),
        jj.astype(np.int64),
        start.astype(np.int64),
        count.astype(np.int64),
        perm.astype(np.int64),
        ct.astype(np.int64),
        np.ascontiguousarray(xyz, dtype=np.float64),
        float(r2),
    )
    n = _count(*args)
    a = np.empty(n, np.int64)
    b = np.empty(n, np.int64)
    p = np.empty(n, np.int64)
    _fill(*args, a, b, p)
    return a, b, p


try:  # pragma: no cover - optional accelerator
    import numba

    _count = numba.njit(cache=True, nogil=True)(_count_py)
    _fill = numba.njit(cache=True, nogil=True)(_fill_py)
except Exception:
    _count = _fill = None


def _lookup_py(start, end, cols, vals, u, v, out):
    for i in range(u.shape[0]):
        lo = start[u[i]]
        hi = end[u[i]]
        x = v[i]
        while lo < hi:
            mid = (lo + hi) // 2
            if cols[mid] < x:
                lo = mid + 1
            else:
                hi = mid
        if lo < end[u[i]] and cols[lo] == x:
            out[i] = vals[lo]


try:  # pragma: no cover - optional accelerator
    import numba

    row_lookup = numba.njit(cache=True, nogil=True)(_lookup_py)
except Exception:
    row_lookup = None

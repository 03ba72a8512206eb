"""The greedy loop of diffusion pruning with source tracing (plain loops; numba-compiled
when numba is importable, same result either way)."""

from __future__ import annotations

import numpy as np


def _find(parent, x):
    while parent[x] != x:
        parent[x] = parent[parent[x]]
        x = parent[x]
    return x


def _greedy_py(order, cq, ct, k_indptr, k_indices, qd_indptr, qd_indices, n_q, n_t, tol, seeded, merge, labels):
    """Fills ``labels[a]`` with the source id of each accepted correspondence (-1 rejected).

    Visits ``order`` (decreasing consistency score). ``a = (q, t)`` is accepted when q and
    t are still free, at most ``tol`` of the accepted correspondences whose query vertex
    lies in the query disc of q are K-inconsistent with it, and its K-consistent accepted
    neighbours all trace to one source (several sources: rejected, Tam et al. 2014's
    "more than one source"). With no accepted neighbour it starts a new source, except
    that ``seeded`` correspondences (the current set during propagation) all share source 0.
    With ``merge``, a correspondence consistent with several sources joins them into one
    (union-find) instead of being discarded. Labels are resolved to their roots at the end.
    """
    parent = np.arange(order.shape[0] + 2, dtype=np.int64)
    acc_of_q = np.full(n_q, -1, np.int64)
    used_t = np.zeros(n_t, np.bool_)
    next_label = 1
    for idx in range(order.shape[0]):
        a = order[idx]
        q = cq[a]
        t = ct[a]
        if acc_of_q[q] >= 0 or used_t[t]:
            continue
        n_ok = 0
        src = -1
        multi = False
        for e in range(k_indptr[a], k_indptr[a + 1]):
            b = k_indices[e]
            s = labels[b]
            if s >= 0:
                n_ok += 1
                s = _find(parent, s)
                if src < 0:
                    src = s
                elif s != src:
                    if merge:
                        lo = min(s, src)
                        hi = max(s, src)
                        parent[hi] = lo
                        src = lo
                    else:
                        multi = True
        n_loc = 0
        for e in range(qd_indptr[q], qd_indptr[q + 1]):
            j = qd_indices[e]
            if j != q and acc_of_q[j] >= 0:
                n_loc += 1
        if (n_loc - n_ok) > tol * n_loc or multi:
            continue
        if seeded[a] and (n_ok == 0 or src == 0):
            src = 0
        elif n_ok == 0:
            src = next_label
            next_label += 1
        labels[a] = src
        acc_of_q[q] = a
        used_t[t] = True
    for i in range(labels.shape[0]):
        if labels[i] >= 0:
            labels[i] = _find(parent, labels[i])
    return next_label


try:  # pragma: no cover - depends on the optional 'fast' extra
    import numba

    _find = numba.njit(cache=True, nogil=True)(_find)
    greedy = numba.njit(cache=True, nogil=True)(_greedy_py)
except Exception:  # numba missing or broken: the plain loop
    greedy = _greedy_py

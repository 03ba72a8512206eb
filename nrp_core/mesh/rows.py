"""Distinct rows of vertex-position and vertex-id arrays, by 1-D sorts instead of ``np.unique(axis=0)``."""

from __future__ import annotations

import numpy as np


def unique_rows_bitwise(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(first_index (u,), inverse (n,))`` of the distinct rows of ``v (n, 3) float64``, rows
    equal bit for bit (as ``np.unique(v, axis=0)``, but by a lexicographic sort of the bits):
    ``first_index[g]`` is the first row of group ``g``, ``inverse[i]`` the group of row ``i``."""
    bits = np.ascontiguousarray(v, dtype=np.float64).view(np.int64).reshape(v.shape)
    order = np.lexsort(bits.T[::-1])  # stable: equal rows keep their order
    srt = bits[order]
    new = np.ones(len(order), dtype=bool)
    new[1:] = (srt[1:] != srt[:-1]).any(axis=1)
    group = np.cumsum(new) - 1
    inverse = np.empty(len(order), dtype=np.int64)
    inverse[order] = group
    return order[new].astype(np.int64), inverse


def unique_id_rows(rows: np.ndarray, n: int, **kwargs):
    """``np.unique`` of the rows of ``rows (m, k <= 3)``, vertex ids below ``n``, with ``kwargs``
    (``return_index``, ``return_counts``): by one int64 key per row (a 1-D sort, far faster than
    ``axis=0``) when ``k`` keys of ``bits(n)`` bits fit in 63 bits, else by rows."""
    bits = max(int(n - 1).bit_length(), 1)
    if bits * rows.shape[1] > 63:
        return np.unique(rows, axis=0, **kwargs)
    key = np.zeros(rows.shape[0], dtype=np.int64)
    for j in range(rows.shape[1]):
        key = (key << bits) | rows[:, j].astype(np.int64)
    return np.unique(key, **kwargs)

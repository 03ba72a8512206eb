"""Choosing psi (the number of parts) from the jumps in sparse cluster sizes (seed Figure 9, Section 9)."""

from __future__ import annotations

import numpy as np


def auto_psi(cluster_sizes: np.ndarray, max_parts: int) -> int:
    """``psi`` = the position of the largest drop ``(s_i - s_{i+1}) / s_1`` among the first
    ``max_parts`` sorted sizes (``s`` padded with 0, so a lone cluster gives 1).

    ``cluster_sizes``: ``(c,)`` sparse cluster sizes, any order. Returns 0 for no clusters.
    """
    s = np.sort(np.asarray(cluster_sizes, dtype=np.float64))[::-1]
    if s.size == 0 or s[0] <= 0:
        return 0
    s = np.concatenate([s[: max_parts + 1], [0.0]])
    drops = (s[:-1] - s[1:]) / s[0]
    drops = drops[:max_parts]
    return int(np.argmax(drops)) + 1

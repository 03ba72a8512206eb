"""Choosing psi (the number of parts) from the jumps in sparse cluster sizes (seed Figure 9, Section 9)."""

from __future__ import annotations

import numpy as np


def auto_psi(cluster_sizes: np.ndarray, max_parts: int, floor: float = 1.0) -> int:
    """``psi`` = the position of the largest size ratio ``s_i / s_{i+1}`` among the first
    ``max_parts`` sorted sizes (the seed's "sudden jumps", scale free).

    ``cluster_sizes``: ``(c,)`` sparse cluster sizes, any order; ``floor``: the size below
    which clusters were discarded as noise (the list is padded with it, so a lone cluster,
    or a run of equal clusters followed by nothing, ends at the last one). Returns 0 for
    no clusters; ties go to the smaller psi.
    """
    s = np.sort(np.asarray(cluster_sizes, dtype=np.float64))[::-1]
    s = s[s > 0]
    if s.size == 0:
        return 0
    s = np.concatenate([s[: max_parts + 1], [max(float(floor), 1e-9)]])
    ratio = s[:-1] / np.maximum(s[1:], 1e-9)
    return int(np.argmax(ratio[:max_parts])) + 1

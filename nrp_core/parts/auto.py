"""Choosing psi (the number of parts) from the jumps in sparse cluster sizes (Tam et al. 2014, Figure 9, Section 9)."""

from __future__ import annotations

import numpy as np


def auto_psi(cluster_sizes: np.ndarray, max_parts: int, floor: float = 1.0) -> int:
    """``psi`` = the position of the largest size ratio ``s_i / s_{i+1}`` among the first
    ``max_parts`` sorted sizes (Tam et al. 2014's "sudden jumps", scale free).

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


def scene_psi(ranked: list[dict]) -> int:
    """``psi`` for a scene from the tier structure of :func:`nrp_core.parts.rank.rank_parts`.

    ``ranked``: the ranked parts (entries with ``tier``, ``mirrored``). Tier 0 holds each
    mesh's best same-side part: psi = its size; when tier 1 (each mesh's best mirror
    image) has a part on as many meshes, psi doubles (the query's limb on every mesh,
    then the other side's). A structural rule, not a jump in scores: it assumes the
    meshes of a scene are instances of one object.
    """
    t0 = [d for d in ranked if d["tier"] == 0 and not d["mirrored"]]
    t1 = [d for d in ranked if d["tier"] == 1 and d["mirrored"]]
    if not t0:
        return min(len(ranked), 1)
    return 2 * len(t0) if len(t1) >= len(t0) else len(t0)

"""Ordering the found parts.

Tiers, in order: with ``interleave`` (a scene), each mesh's best same-side part, then
each mesh's best mirror-image part (``mirrored``, see :mod:`nrp_core.parts.chirality`),
then each mesh's second best same-side part, and so on; "best" within a mesh and side =
the highest ``quality`` (the negated mean squared SHOT distance along the dense map:
the part whose propagated correspondences look most like the query). Without
``interleave``: all same-side parts, then all mirror images. Within a tier: by
``size`` (sparse support, the seed's ranking).
"""

from __future__ import annotations


def rank_parts(found: list[dict], interleave: bool) -> list[dict]:
    """Sorted copy of ``found``; each entry gets ``tier`` and a descending ``score``.

    Entries need ``mirrored`` (bool), ``mesh`` (int), ``quality`` (float, higher is
    better), ``size`` (float >= 0) and ``cluster`` (int, tie break). ``tier`` =
    (rank within mesh and side, mirrored) numbered from 0; ``score`` = ``size`` shifted by
    ``(n_tiers - 1 - tier) * max size`` so scores descend along the order.
    """
    if not found:
        return []
    tiers = []
    for d in found:
        r = 0
        if interleave:
            peers = [e for e in found if e["mirrored"] == d["mirrored"] and e["mesh"] == d["mesh"]]
            r = sum(1 for e in peers if (e["quality"], -e["cluster"]) > (d["quality"], -d["cluster"]))
        tiers.append((r, int(d["mirrored"])))
    uniq = sorted(set(tiers))
    order = sorted(range(len(found)), key=lambda i: (tiers[i], -found[i]["size"], found[i]["cluster"]))
    top = max(max(d["size"] for d in found), 1.0)
    out = []
    for i in order:
        j = uniq.index(tiers[i])
        out.append({**found[i], "tier": j, "score": float((len(uniq) - 1 - j) * top + found[i]["size"])})
    return out

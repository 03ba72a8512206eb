"""Ordering the found parts.

Tiers, in order: with ``interleave`` (a scene), each mesh's best same-side part, then
each mesh's best mirror-image part (``mirrored``, see :mod:`nrp_core.parts.chirality`),
then each mesh's second best same-side part, and so on. Without ``interleave``: all
same-side parts, then all mirror images. Within a tier: by ``size`` (sparse support,
Tam et al. 2014's ranking).

"Best" within a mesh and side = the highest ``quality`` (the negated mean squared SHOT
distance along the dense map, per chance level: the part whose propagated
correspondences look most like the query), less ``context deviation / context_scale``
beyond the references' own spread, when the parts carry a ``signature`` (:mod:`nrp_core.parts.context`): how far the part's
place on its mesh is from the consensus of the other meshes' best parts. A front leg
whose SHOT happens to fit a back-leg query better than the deformed back leg itself
then still loses (its anchor sits at another place of the body).
"""

from __future__ import annotations

import numpy as np

from nrp_core.parts.context import context_deviation

#: deviations up to this multiple of the references' median deviation are free (pose
#: noise among parts that do sit at the same place)
CONTEXT_SLACK = 1.5


def _tiers(found, interleave, score):
    tiers = []
    for i, d in enumerate(found):
        r = 0
        if interleave:
            peers = [j for j, e in enumerate(found) if e["mirrored"] == d["mirrored"] and e["mesh"] == d["mesh"]]
            r = sum(1 for j in peers if (score[j], -found[j]["cluster"]) > (score[i], -d["cluster"]))
        tiers.append((r, int(d["mirrored"])))
    return tiers


def _pair_penalty(found, tiers, meshes, pair_distance):
    """``(p,) float64`` per mirror-image part, how far its anchor's geodesic distance to its
    mesh's best same-side part (``pair_distance(anchor, anchor)``, sqrt(area) units) lies
    from the median of the other meshes' best mirror-image parts, beyond
    ``CONTEXT_SLACK`` x those references' own median deviation; 0 elsewhere. The left-right
    distance of a pair of limbs is the same on every instance of an object; a region that
    merely looks like the limb (a head tip for a hoof) sits at another distance."""
    n = len(found)
    pd = np.full(n, np.nan)
    best = {d["mesh"]: i for i, d in enumerate(found) if not d["mirrored"] and tiers[i][0] == 0}
    for i, d in enumerate(found):
        j = best.get(d["mesh"])
        if d["mirrored"] and j is not None:
            pd[i] = pair_distance(d["anchor"], found[j]["anchor"])
    ref = np.array([d["mirrored"] and tiers[i][0] == 0 and np.isfinite(pd[i]) for i, d in enumerate(found)])
    dev = np.zeros(n)
    for i in np.flatnonzero(np.isfinite(pd)):
        other = ref & (meshes != meshes[i])
        if other.any():
            dev[i] = abs(pd[i] - float(np.median(pd[other])))
    if not ref.any():
        return dev
    slack = CONTEXT_SLACK * float(np.median(dev[ref]))
    return np.maximum(0.0, dev - slack)


def rank_parts(
    found: list[dict], interleave: bool, context_scale: float = 0.0, passes: int = 2, pair_distance=None
) -> list[dict]:
    """Sorted copy of ``found``; each entry gets ``tier``, ``side_rank`` (rank within its mesh
    and side, 0 = best), ``context_dev``, ``pair_penalty`` and a descending ``score``.

    Entries need ``mirrored`` (bool), ``mesh`` (int), ``quality`` (float, higher is
    better), ``size`` (float >= 0) and ``cluster`` (int, tie break); optionally
    ``signature`` ((n_q,) float64) and ``anchor`` (int scene vertex). With ``interleave``, ``context_scale > 0`` and
    signatures: the references are each mesh's best part per side (by quality, then by
    the corrected quality, ``passes`` times), ``context_dev`` the median deviation from the
    references on other meshes (sqrt(area) units) and the ranking quality
    ``quality - max(0, context_dev - CONTEXT_SLACK * median reference deviation) / context_scale``. ``tier`` = (rank within mesh and side,
    mirrored) numbered from 0; ``score`` = ``size`` shifted by ``(n_tiers - 1 - tier) * max
    size`` so scores descend along the order. ``pair_distance(a, b)`` (optional, with
    anchors): mirror-image parts are also judged by their anchor's distance to their mesh's
    best same-side part against the other meshes' (:func:`_pair_penalty`, same scale).
    """
    if not found:
        return []
    score = [float(d["quality"]) for d in found]
    dev = np.zeros(len(found))
    pen = np.zeros(len(found))
    use_ctx = interleave and context_scale > 0 and all(d.get("signature") is not None for d in found)
    tiers = _tiers(found, interleave, score)
    if use_ctx:
        sig = np.stack([d["signature"] for d in found])
        meshes = np.array([d["mesh"] for d in found])
        for _ in range(passes):
            ref = np.array([t[0] == 0 for t in tiers])
            dev = context_deviation(sig, meshes, ref)
            slack = CONTEXT_SLACK * float(np.median(dev[ref]))  # the references' own spread
            score = [float(d["quality"]) - max(0.0, float(dev[i]) - slack) / context_scale for i, d in enumerate(found)]
            tiers = _tiers(found, interleave, score)
        if pair_distance is not None and all(d.get("anchor") is not None for d in found):
            for _ in range(passes):
                pen = _pair_penalty(found, tiers, meshes, pair_distance)
                score2 = [score[i] - pen[i] / context_scale for i in range(len(found))]
                tiers = _tiers(found, interleave, score2)
    uniq = sorted(set(tiers))
    order = sorted(range(len(found)), key=lambda i: (tiers[i], -found[i]["size"], found[i]["cluster"]))
    top = max(max(d["size"] for d in found), 1.0)
    out = []
    for i in order:
        j = uniq.index(tiers[i])
        out.append(
            {
                **found[i],
                "tier": j,
                "side_rank": int(tiers[i][0]),
                "context_dev": float(dev[i]),
                "pair_penalty": float(pen[i]),
                "score": float((len(uniq) - 1 - j) * top + found[i]["size"]),
            }
        )
    return out

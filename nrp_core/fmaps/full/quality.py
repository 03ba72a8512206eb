"""How far a full map can be trusted: one score in [0, 1] from what the matcher saw.

A wrong full map is almost always a whole-body mistake: a left/right flip (orientation
reversed), a half-turn or a limb swap (orientation kept, but another map of similar merit
existed), or a twist that has to stretch the source to lay it on the target. The score
multiplies three factors, each in [0, 1]:

- ``orientation``: the chosen map's local chirality (+1 keeps orientation everywhere, -1
  mirrors), mapped linearly from ``CHIRALITY_RANGE`` to [0, 1];
- ``decisiveness``: ``1 - exp(-margin / MARGIN_SCALE)``, where ``margin`` is how far the
  chosen map's score lies above the best candidate with a substantially different map
  (the finalists' round when there was one, else the coarse selection): when two different
  maps are nearly as good, the matcher had to guess;
- ``stretch``: ``exp(-distortion / DISTORTION_SCALE)``, the elastic step's ARAP distortion
  (relative energy; 1 when the elastic step is off).

:data:`LOW_QUALITY` is the level below which ``nrp match`` and the add-on warn.
"""

from __future__ import annotations

import math

#: local chirality mapped to the orientation factor: at or below the first 0, at or above the second 1
CHIRALITY_RANGE = (0.1, 0.6)
#: score margin (finalists' or selection units) at which the decisiveness factor reaches 1 - 1/e
MARGIN_SCALE = 0.2
#: ARAP distortion at which the stretch factor falls to 1/e
DISTORTION_SCALE = 0.1
#: below this quality a map is reported as probably wrong
LOW_QUALITY = 0.3


def map_quality(chirality: float, margin: float | None, distortion: float | None) -> dict:
    """``{'quality', 'orientation', 'decisiveness', 'stretch', 'chirality', 'margin', 'distortion'}``.

    ``margin``: ``None`` when no substantially different candidate was left (decisive: 1);
    ``distortion``: ``None`` without the elastic step (stretch: 1).
    """
    lo, hi = CHIRALITY_RANGE
    orientation = min(max((chirality - lo) / (hi - lo), 0.0), 1.0)
    decisiveness = 1.0 if margin is None else 1.0 - math.exp(-max(margin, 0.0) / MARGIN_SCALE)
    stretch = 1.0 if distortion is None else math.exp(-max(distortion, 0.0) / DISTORTION_SCALE)
    return {
        "quality": orientation * decisiveness * stretch,
        "orientation": orientation,
        "decisiveness": decisiveness,
        "stretch": stretch,
        "chirality": float(chirality),
        "margin": None if margin is None else float(margin),
        "distortion": None if distortion is None else float(distortion),
    }


def quality_of(meta: dict) -> float | None:
    """The quality score stored in a map's ``meta`` (``meta['quality']['quality']``), or None
    (partial modes, maps written before the score existed)."""
    q = (meta or {}).get("quality")
    return float(q["quality"]) if isinstance(q, dict) and q.get("quality") is not None else None


def low_quality_warning(meta: dict, name: str) -> str | None:
    """The warning for a map whose quality is below :data:`LOW_QUALITY`, else None."""
    q = quality_of(meta)
    if q is None or q >= LOW_QUALITY:
        return None
    parts = meta.get("quality") or {}
    why = min(("orientation", "decisiveness", "stretch"), key=lambda k: parts.get(k, 1.0))
    reason = {
        "orientation": "it reverses orientation in places (a left/right flip)",
        "decisiveness": "another, different map scored almost as well (a flip, half-turn or limb swap is likely)",
        "stretch": "laying the source onto the target needs a lot of stretching",
    }[why]
    return (
        f"the map of '{name}' is probably wrong (quality {q:.2f} < {LOW_QUALITY}): {reason}. "
        "Fix: check it (Blender: Show Colors); if the shapes really match, make the meshes cleaner "
        "(one body, no loose pieces), or match in the other direction."
    )

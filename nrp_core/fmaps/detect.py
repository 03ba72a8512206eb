"""Decide whether shapes are complete or partial (``match_shapes(mode='auto')``).

A shape counts as partial when its boundary is long relative to its size:
``boundary_length / sqrt(area) > 0.5`` (a closed surface has 0; a scan with a few small
holes stays well below; a cut-off limb or half body is well above). Between two partial
shapes ``partial2partial``; one partial, one closed -> ``partial`` with the partial one as
the source (if the TARGET is the partial one the request is refused with a fix).
"""

from __future__ import annotations

import numpy as np

from nrp_core.mesh.shape import Shape

BOUNDARY_RATIO = 0.5


def boundary_ratio(shape: Shape) -> float:
    """Total boundary-edge length divided by ``sqrt(area)`` (0 for a closed surface)."""
    b = shape.boundary_edges
    if b.size == 0:
        return 0.0
    length = np.linalg.norm(shape.vertices[b[:, 0]] - shape.vertices[b[:, 1]], axis=1).sum()
    return float(length / max(shape.sqrt_area, 1e-300))


def detect_mode(source: Shape, target: Shape) -> tuple[str, dict]:
    """``(mode, info)``: mode in {'full', 'partial', 'partial2partial'}; info holds the measures."""
    rs, rt = boundary_ratio(source), boundary_ratio(target)
    area_ratio = source.area / max(target.area, 1e-300)
    ps, pt = rs > BOUNDARY_RATIO, rt > BOUNDARY_RATIO
    info = {"source_boundary_ratio": rs, "target_boundary_ratio": rt, "area_ratio": area_ratio}
    if ps and pt:
        return "partial2partial", info
    if ps:
        return "partial", info
    if pt:
        # full source, partial target: matching a whole into a part; treat as partial-to-partial
        return "partial2partial", info
    return "full", info

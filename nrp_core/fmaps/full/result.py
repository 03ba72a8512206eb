"""The result of full-to-full matching (:class:`FullResult`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class FullResult:
    """``T (n1,) int64`` internal target vertex per internal source vertex; ``C (k, k)``;
    ``residual (n1,)`` spectral-embedding distance; ``meta`` dict; ``candidates``: ``(label,
    tag, C after the coarse ZoomOut)`` of every scored candidate, for diagnostics; with the
    elastic step ``surface_face (n1,) int64`` / ``surface_bary (n1, 3)``: each source vertex's
    image as a point on the target surface (internal target face and barycentric weights),
    else None."""

    T: np.ndarray
    C: np.ndarray
    residual: np.ndarray
    meta: dict = field(default_factory=dict)
    candidates: list = field(default_factory=list)
    surface_face: np.ndarray | None = None
    surface_bary: np.ndarray | None = None

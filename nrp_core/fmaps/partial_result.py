"""The result of the partial matchers (part -> whole and partial -> partial)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class PartialResult:
    """``T (n_part,) int64`` whole vertex or -1; ``confidence (n_part,)``; ``target_region (n_whole,) bool``;
    ``C (k_part, k_whole) float64``: the functional map (pull-back convention, ``Phi_part C ~
    Phi_whole[T]``; on the rigid path fitted to the placement's pointwise map; ``(0, 0)`` when
    no functional map was solved); ``meta``: how the map was made."""

    T: np.ndarray
    confidence: np.ndarray
    target_region: np.ndarray
    C: np.ndarray
    meta: dict = field(default_factory=dict)

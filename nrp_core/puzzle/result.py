"""The :class:`PuzzleResult` returned by :func:`nrp_core.puzzle.solve_puzzle`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from nrp_core.maps import Map


@dataclass
class PuzzleResult:
    """Everything a puzzle solve produces, in the pieces' ORIGINAL vertex indices.

    ``pairs``: ``{(i, j): Map}`` piece i -> piece j for every ordered pair that overlaps
    (``Map.target`` int64 (n_i,) original vertex of piece j or -1; ``Map.extras['target_region']``
    uint8 (n_j,) the overlap on piece j). ``labels``: list of int64 (n_i,) global label per
    vertex (-1 none); two vertices of different pieces with the same label correspond.
    ``confidence``: list of float32 (n_i,) in [0, 1]. ``extra``: sorted indices of pieces that
    overlap nothing. ``overlap``: (N, N) float64, fraction of piece i's area found in piece j.
    ``reference``: index of the piece the virtual template was grown from; ``order``: the order
    in which pieces joined it. ``n_labels``: size of the virtual template.
    """

    pairs: dict[tuple[int, int], Map]
    labels: list[np.ndarray]
    confidence: list[np.ndarray]
    extra: list[int]
    overlap: np.ndarray
    reference: int
    order: list[int]
    n_labels: int
    meta: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary (what ``nrp puzzle`` writes to ``summary.json``)."""
        return {
            "n_pieces": len(self.labels),
            "reference": int(self.reference),
            "order": [int(i) for i in self.order],
            "extra": [int(i) for i in self.extra],
            "n_labels": int(self.n_labels),
            "pairs": [[int(i), int(j)] for (i, j) in sorted(self.pairs)],
            "matched_fraction": {f"{i}__{j}": m.matched_fraction for (i, j), m in sorted(self.pairs.items())},
            "labelled_fraction": [float((lab >= 0).mean()) if lab.size else 0.0 for lab in self.labels],
            "overlap": np.round(self.overlap, 4).tolist(),
            "meta": self.meta,
        }

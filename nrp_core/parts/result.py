"""The result of :func:`nrp_core.parts.find_parts` and its map-file form."""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np


@dataclass
class PartsResult:
    """Parts found on the target, best first (``K`` parts, ``n`` = the query's ORIGINAL vertex count).

    - ``maps (K, n) int64``: for each part and query vertex (original numbering), the
      target vertex in the ORIGINAL numbering of the target mesh ``target_index[k]``, -1 none;
    - ``target_index (K,) int64``: which target mesh (position in the list; 0 for one Shape);
    - ``confidence (K, n) float32`` in [0, 1]: local isometric agreement of each
      correspondence (0 where unmatched);
    - ``scores (K,) float64``: sparse cluster size |C'_i| (Tam et al. 2014's ranking), descending;
    - ``sizes (K,) int64``: matched query vertices of each dense part;
    - ``cluster_sizes (c,) int64``: every sparse cluster size, descending (Tam et al. 2014, Figure 9);
    - ``labels (N,) int64``: per target vertex (ORIGINAL ids of the target meshes laid end to end,
      mesh ``m`` at ``target_offsets[m]:target_offsets[m + 1]``), the best part whose whole region
      holds it, -1 none; ``inverse (N,) int64``: that part's query vertex (original id), -1 none;
      ``target_offsets (M+1,) int64``;
    - ``psi_auto``: whether K was chosen automatically; ``timings``: seconds per stage
      (the rows of Tam et al. 2014's Table 1); ``params``: the parameters used; ``info``: counts.
    """

    maps: np.ndarray
    target_index: np.ndarray
    confidence: np.ndarray
    scores: np.ndarray
    sizes: np.ndarray
    cluster_sizes: np.ndarray
    psi_auto: bool
    labels: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    inverse: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    target_offsets: np.ndarray = field(default_factory=lambda: np.zeros(1, np.int64))
    timings: dict = field(default_factory=dict)
    params: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    @property
    def k(self) -> int:
        return int(self.maps.shape[0])

    def meta(self) -> dict:
        return {
            "method": "nrp parts (Tam et al. 2014)",
            "k": self.k,
            "psi_auto": self.psi_auto,
            "timings_s": self.timings,
            "params": self.params,
            "info": self.info,
        }

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Arrays of the ``nrp parts`` output file (see docs/contracts.md)."""
        return {
            "maps": self.maps.astype(np.int64),
            "scores": self.scores.astype(np.float64),
            "sizes": self.sizes.astype(np.int64),
            "confidence": self.confidence.astype(np.float32),
            "target_index": self.target_index.astype(np.int64),
            "cluster_sizes": self.cluster_sizes.astype(np.int64),
            "labels": self.labels.astype(np.int64),
            "inverse": self.inverse.astype(np.int64),
            "target_offsets": self.target_offsets.astype(np.int64),
            "meta": np.array(json.dumps(self.meta(), default=float)),
        }

    def mesh_labels(self, mesh: int) -> tuple[np.ndarray, np.ndarray]:
        """``(labels, inverse)`` of target mesh ``mesh``, each ``(n_original,) int64`` (see above)."""
        a, b = int(self.target_offsets[mesh]), int(self.target_offsets[mesh + 1])
        return self.labels[a:b], self.inverse[a:b]

"""Training data: shapes with per-vertex labels = the reference vertex each vertex corresponds to.

FAUST_r (``faust_r_5k``): each shape's ``.vts`` lists, per template row, one of its
vertices; composing two shapes' rows gives ``label[v_i] = v_ref``. Vertices not listed
(about 30%) get label ``-1`` and are **ignored in the loss** (and in the evaluation).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from nrp_core.datasets import bcicp_ground_truth
from nrp_core.errors import NRPInputError

FAUST_TRAIN = tuple(f"tr_reg_{i:03d}" for i in range(80))
FAUST_TEST = tuple(f"tr_reg_{i:03d}" for i in range(80, 100))
FAUST_REFERENCE = "tr_reg_000"


@dataclass(frozen=True)
class LabelledShape:
    """A mesh path and its labels ``(n,) int64``: reference vertex per vertex (original order), -1 none."""

    name: str
    mesh: Path
    labels: np.ndarray


def faust_root(data_dir: str | os.PathLike) -> Path:
    root = Path(data_dir) / "faust_r_5k"
    if not (root / "off").is_dir() or not (root / "corres").is_dir():
        raise NRPInputError(
            f"'{root}' is not the FAUST_r folder (needs off/ and corres/). Fix: pass the shared data folder."
        )
    return root


def n_vertices_off(path: str | os.PathLike) -> int:
    """Vertex count from an OFF header (no full parse)."""
    with open(path) as fh:
        head = fh.readline().strip()
        line = head[3:].strip() if head.upper().startswith("OFF") and len(head) > 3 else fh.readline().strip()
        while not line or line.startswith("#"):
            line = fh.readline().strip()
        return int(line.split()[0])


def faust_labelled(
    data_dir: str | os.PathLike, names=FAUST_TRAIN, reference: str = FAUST_REFERENCE
) -> list[LabelledShape]:
    """FAUST_r shapes ``names`` labelled with vertices of ``reference`` (through the template rows)."""
    root = faust_root(data_dir)
    out = []
    for nm in names:
        mesh = root / "off" / f"{nm}.off"
        n = n_vertices_off(mesh)
        lab = bcicp_ground_truth(root / "corres" / f"{nm}.vts", root / "corres" / f"{reference}.vts", n)
        out.append(LabelledShape(nm, mesh, lab))
    return out

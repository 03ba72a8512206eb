"""Readers for the benchmark formats in ``../shared/data`` (see its README).

Everything returns numpy arrays read from the given paths; nothing is copied. Map
convention of the returned arrays: one entry per SOURCE vertex, 0-based target vertex,
-1 for "no counterpart" (``int64``).

- BCICP ``.vts`` (faust_r_5k, tosca_r_5k_iso): 1-based template rows -> :func:`read_vts_rows`,
  :func:`bcicp_ground_truth` (``T_AB[A.vts[k]-1] = B.vts[k]-1``; also ``.sym.vts``).
- ``.map`` (pfarm, shrec16_cuts_sample): 0-based, one line per source vertex -> :func:`read_map_0based`.
- partial_smal ``.vts``: 0-based with -1 -> :func:`read_map_0based` (same parser).
- ``lion2cat``: 0-based cat vertex per lion vertex -> :func:`read_map_0based`.
- ``landmarks.txt`` rows ``cat_vid lion_vid`` -> :func:`read_landmarks`.
- ``test_pairs.txt`` (tab separated) -> :func:`read_pairs`.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from nrp_core.errors import NRPInputError
from nrp_core.input_files import read_input_text


def find_shared_data(required: str = "") -> Path | None:
    """The folder of the public benchmark sets, or ``None``: ``$NRP_DATA_DIR``, else
    ``shared/data`` beside (or one level above) this checkout. With ``required`` (e.g.
    ``"faust_r_5k"``) only a folder that holds that subfolder counts. Data is read by
    path from there, never copied (the sets are not freely licensed)."""
    repo = Path(__file__).resolve().parents[1]
    env = os.environ.get("NRP_DATA_DIR")
    candidates = ([Path(env)] if env else []) + [
        repo.parent / "shared" / "data",
        repo.parent.parent / "shared" / "data",
    ]
    for c in candidates:
        if (c / required).is_dir() if required else c.is_dir():
            return c
    return None


def _read_ints(path: str | os.PathLike) -> np.ndarray:
    p = Path(path)
    text = read_input_text(p, "ground truth")
    try:
        txt = text.split()
        vals = np.array([float(x) for x in txt], dtype=np.float64)
    except (ValueError, UnicodeDecodeError) as exc:
        raise NRPInputError(
            f"cannot read ground truth '{p}': not a list of integers ({exc}). Fix: pass a .vts/.map text file."
        ) from None
    vals = np.where(np.isfinite(vals), vals, -1)
    if np.any(vals != np.round(vals)):
        raise NRPInputError(f"ground truth '{p}' holds non-integer values. Fix: pass vertex indices.")
    return vals.astype(np.int64)


def read_vts_rows(path: str | os.PathLike) -> np.ndarray:
    """BCICP ``.vts``: ``(r,) int64`` 0-based vertex id per template row (file is 1-based)."""
    rows = _read_ints(path) - 1
    if rows.size and rows.min() < 0:
        raise NRPInputError(
            f"'{path}' has ids < 1, so it is not a 1-based BCICP .vts. Fix: read it with read_map_0based()."
        )
    return rows


def bcicp_ground_truth(vts_a: str | os.PathLike, vts_b: str | os.PathLike, n_a: int) -> np.ndarray:
    """Ground truth A -> B ``(n_a,) int64`` from two BCICP .vts files; -1 where A has no template row.

    Pass ``B.sym.vts`` as ``vts_b`` for the symmetric (left/right flipped) ground truth.
    """
    ra, rb = read_vts_rows(vts_a), read_vts_rows(vts_b)
    if ra.shape != rb.shape:
        raise NRPInputError(
            f"'{vts_a}' and '{vts_b}' have {ra.size} and {rb.size} rows; BCICP files of one collection have the same count. Fix: use files of the same dataset."
        )
    if ra.max(initial=-1) >= n_a:
        raise NRPInputError(
            f"'{vts_a}' refers to vertex {ra.max() + 1} but the shape has {n_a}. Fix: use the mesh the file belongs to."
        )
    gt = np.full(n_a, -1, dtype=np.int64)
    gt[ra] = rb  # repeated ids: the last row wins (all rows denote the same template point)
    return gt


def read_map_0based(path: str | os.PathLike) -> np.ndarray:
    """``(n,) int64`` 0-based map, one line per source vertex, -1 (or NaN) for none."""
    m = _read_ints(path)
    if m.size and m.min() < -1:
        raise NRPInputError(f"'{path}' holds values below -1. Fix: pass a 0-based map (-1 = no counterpart).")
    return m


def read_landmarks(path: str | os.PathLike) -> np.ndarray:
    """``(L, 2) int64`` landmark rows as stored (pyfm_cat_lion: ``cat_vid lion_vid``, 0-based)."""
    m = _read_ints(path)
    if m.size % 2:
        raise NRPInputError(f"'{path}' does not have two columns. Fix: one 'a b' pair per line.")
    return m.reshape(-1, 2)


def read_pairs(path: str | os.PathLike) -> list[tuple[str, str]]:
    """``test_pairs.txt``: list of ``(A, B)`` names (blank lines skipped)."""
    out = []
    for line in Path(path).read_text().splitlines():
        parts = line.split()
        if len(parts) >= 2:
            out.append((parts[0], parts[1]))
    return out


@dataclass(frozen=True)
class Pair:
    """One benchmark pair: mesh paths, a ground-truth loader and the kind of problem."""

    name: str
    source: Path
    target: Path
    kind: str  # "full", "partial" (part -> whole) or "partial2partial"
    gt_path: Path
    gt_format: str  # "bcicp" | "map0" | "npy0" (an int .npy, one 0-based target vertex per source vertex)
    gt_b_path: Path | None = None
    sym_b_path: Path | None = None

    def ground_truth(self, n_source: int) -> np.ndarray:
        if self.gt_format == "bcicp":
            return bcicp_ground_truth(self.gt_path, self.gt_b_path, n_source)
        if self.gt_format == "npy0":
            return np.load(self.gt_path, allow_pickle=False).astype(np.int64).reshape(-1)
        return read_map_0based(self.gt_path)

    def symmetric_ground_truth(self, n_source: int) -> np.ndarray | None:
        if self.sym_b_path is None or not self.sym_b_path.is_file():
            return None
        return bcicp_ground_truth(self.gt_path, self.sym_b_path, n_source)


_SMAL = re.compile(r"^(cuts_\d+_[a-z]+_\d+)_(cuts_\d+_[a-z]+_\d+)$")


def dataset_pairs(data_dir: str | os.PathLike, name: str) -> list[Pair]:
    """All evaluation pairs of one set in ``data_dir`` (the shared data folder).

    ``name``: ``faust``, ``tosca``, ``pfarm``, ``smal``, ``shrec16``, ``catlion``, ``shrec19``
    (the dev half, ``shrec19_dev``: 62 full pairs of differently meshed humans).
    """
    d = Path(data_dir)
    if name in ("faust", "tosca"):
        root = d / ("faust_r_5k" if name == "faust" else "tosca_r_5k_iso")
        out = []
        for a, b in read_pairs(root / "test_pairs.txt"):
            out.append(
                Pair(
                    f"{a}__{b}",
                    root / "off" / f"{a}.off",
                    root / "off" / f"{b}.off",
                    "full",
                    root / "corres" / f"{a}.vts",
                    "bcicp",
                    root / "corres" / f"{b}.vts",
                    root / "corres" / f"{b}.sym.vts",
                )
            )
        return out
    if name == "pfarm":
        root = d / "pfarm"
        return [
            Pair(
                m.stem,
                root / "shapes" / (m.stem.rsplit("_smpl-base-neutro", 1)[0] + ".off"),
                root / "shapes" / "smpl-base-neutro.off",
                "partial",
                m,
                "map0",
            )
            for m in sorted((root / "maps").glob("*.map"))
        ]
    if name == "smal":
        root = d / "partial_smal" / "train"
        out = []
        for m in sorted((root / "maps").glob("*.vts")):
            g = _SMAL.match(m.stem)
            if g:
                out.append(
                    Pair(
                        m.stem,
                        root / "shapes" / f"{g.group(1)}.off",
                        root / "shapes" / f"{g.group(2)}.off",
                        "partial2partial",
                        m,
                        "map0",
                    )
                )
        return out
    if name == "shrec16":
        root = d / "shrec16_cuts_sample"
        out = []
        for split in ("train", "test"):
            for m in sorted((root / split / "maps").glob("*.map")):
                a, b = m.stem.split("_", 1)
                out.append(
                    Pair(
                        f"{split}:{m.stem}",
                        root / split / "shapes" / f"{a}.off",
                        root / split / "shapes" / f"{b}.off",
                        "partial",
                        m,
                        "map0",
                    )
                )
        return out
    if name == "catlion":
        root = d / "pyfm_cat_lion"
        return [Pair("lion__cat", root / "lion-00.off", root / "cat-00.off", "full", root / "lion2cat", "map0")]
    if name == "shrec19":
        root = d / "shrec19_dev"
        pairs = [
            tuple(line.strip().split(",")) for line in (root / "pairs.txt").read_text().splitlines() if line.strip()
        ]
        return [
            Pair(
                f"{a}_{b}",
                root / "off" / f"{a}.off",
                root / "off" / f"{b}.off",
                "full",
                root / "gt_pairs" / f"{a}_{b}.npy",
                "npy0",
            )
            for a, b in pairs
        ]
    raise NRPInputError(f"unknown data set '{name}'. Fix: one of faust, tosca, pfarm, smal, shrec16, catlion, shrec19.")

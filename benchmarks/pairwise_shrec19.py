"""SHREC'19 dev half: nrp and pyFM on the same 62 pairs of differently meshed humans, same run.

    .venv/bin/python benchmarks/pairwise_shrec19.py                 # all 62 pairs, nrp + pyFM
    .venv/bin/python benchmarks/pairwise_shrec19.py --no-pyfm --pairs 15_22,26_17

Writes ``benchmarks/results/pairwise_shrec19<tag>.json``: machine, versions, per pair and per
method two errors and the time, the means, the count of pairs above 10 and the median
seconds (nrp over pyFM as a ratio):

- ``dense`` (x100): mean geodesic error / sqrt(target area) over the source vertices with
  ground truth. Targets of at most ``--dense-all`` vertices: every such vertex. Larger
  targets: every source vertex whose true image lies in a fixed sample of target vertices
  (``--dense-sample`` drawn at random, seed 0, plus the 6890 SMPL points), i.e. a uniform
  sample of the source by preimage, evaluated exactly; the geodesic rows of a 60k-vertex
  target cost minutes per thousand, so every row is not affordable on 2 cores;
- ``smpl`` (x100): the official SHREC'19 protocol: the 6890 SMPL points of the source
  (``smpl_corres``), the geodesic distance between each one's image and its true image on the
  target, divided by the largest geodesic distance among the target's SMPL points.

Geodesic rows (heat method, :class:`nrp_core.evaluate.GeodesicRows`) are cached per target
under ``--rows-cache`` (default a temporary folder), so a rerun costs only the matching.
Data is read from the shared folder by path (``$NRP_DATA_DIR`` or ../shared/data).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "benchmarks"))

from bench_pairwise import pyfm_map, versions  # noqa: E402

from nrp_core import datasets  # noqa: E402
from nrp_core.evaluate import GeodesicRows  # noqa: E402
from nrp_core.match import match_shapes  # noqa: E402
from nrp_core.mesh import load_shape  # noqa: E402


class TargetRows:
    """Geodesic rows of one target from a fixed set of its vertices (original ids), cached on disk."""

    def __init__(self, shape, shape_id: str, smpl: np.ndarray, dense_all: int, dense_sample: int, cache: Path):
        n = shape.n_original
        if n <= dense_all:
            sources = np.arange(n)
        else:
            rng = np.random.default_rng(0)
            sources = np.union1d(rng.choice(n, min(dense_sample, n), replace=False), smpl)
        self.sources = np.asarray(sources, dtype=np.int64)  # sorted original ids
        self.all_vertices = n <= dense_all
        path = cache / f"rows_{shape_id}_{n}_{len(self.sources)}.npy"
        if path.is_file():
            self.D = np.load(path, mmap_mode="r")
        else:
            internal = shape.original_to_internal_indices(self.sources)
            D = GeodesicRows(shape).rows(np.maximum(internal, 0))  # (s, n_internal) float32
            D = D[:, np.maximum(shape.original_to_internal, 0)]  # columns in original ids
            D[:, shape.original_to_internal < 0] = np.nan
            D[internal < 0] = np.nan
            np.save(path, D)
            self.D = D
        self.sqrt_area = shape.sqrt_area
        smpl_rows = np.searchsorted(self.sources, smpl)
        self.smpl_diameter = float(np.nanmax(np.asarray(self.D[smpl_rows][:, smpl])))

    def errors(self, pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
        """Geodesic distance between ``pred[i]`` and ``gt[i]`` for the ``i`` whose gt is a row source.

        Unmatched points (``pred < 0``) count as NaN (reported apart)."""
        pos = np.searchsorted(self.sources, gt)
        ok = (gt >= 0) & (pos < len(self.sources))
        ok[ok] &= self.sources[pos[ok]] == gt[ok]
        idx = np.flatnonzero(ok)
        out = np.full(idx.size, np.nan)
        good = pred[idx] >= 0
        out[good] = np.asarray(self.D[pos[idx[good]], pred[idx[good]]], dtype=np.float64)
        return out


def scores(pred: np.ndarray, gt: np.ndarray, smpl_s: np.ndarray, smpl_t: np.ndarray, rows: TargetRows) -> dict:
    """``dense`` and ``smpl`` errors (x100) of one map, and the share of points left unmatched."""
    e = rows.errors(pred, gt)
    es = rows.errors(pred[smpl_s], smpl_t)  # SMPL point j: source vertex smpl_s[j], truth smpl_t[j]
    return {
        "dense": 100 * float(np.nanmean(e)) / rows.sqrt_area,
        "n_dense": int(e.size),
        "smpl": 100 * float(np.nanmean(es)) / rows.smpl_diameter,
        "unmatched_fraction": float(np.mean(np.isnan(e))),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-pyfm", action="store_true")
    ap.add_argument("--pairs", default="", help="comma-separated a_b names (default: all 62)")
    ap.add_argument("--dense-all", type=int, default=16000, help="targets up to this many vertices: every gt vertex")
    ap.add_argument("--dense-sample", type=int, default=3000, help="larger targets: this many sampled target vertices")
    ap.add_argument("--rows-cache", default=str(Path(tempfile.gettempdir()) / "nrp_shrec19_rows"))
    ap.add_argument("--tag", default="")
    args = ap.parse_args()
    root = datasets.find_shared_data()
    if root is None:
        raise SystemExit("shared data not found: set NRP_DATA_DIR")
    pairs = datasets.dataset_pairs(root, "shrec19")
    if args.pairs:
        keep = set(args.pairs.split(","))
        pairs = [p for p in pairs if p.name in keep]
    pairs.sort(key=lambda p: p.target.stem)  # pairs sharing a target reuse its rows
    cache = Path(args.rows_cache)
    cache.mkdir(parents=True, exist_ok=True)
    smpl_dir = root / "shrec19_dev" / "smpl_corres"
    smpl = {}
    t_start = time.perf_counter()
    per_pair, rows, rows_key = [], None, None
    for p in pairs:
        a, b = p.source.stem, p.target.stem
        for k in (a, b):
            if k not in smpl:
                smpl[k] = np.loadtxt(smpl_dir / f"{k}.txt", dtype=np.int64).reshape(-1)
        row: dict = {"pair": p.name}
        t0 = time.perf_counter()
        try:
            s, t = load_shape(p.source), load_shape(p.target)
            m = match_shapes(s, t, "full")
            row["time_nrp_s"] = time.perf_counter() - t0
        except Exception as exc:  # recorded, never hidden
            row["nrp_error"] = f"{type(exc).__name__}: {exc}"
            per_pair.append(row)
            print(json.dumps(row), flush=True)
            continue
        row.update({"n_source": s.n_original, "n_target": t.n_original, "components": [s.n_components, t.n_components]})
        if "quality" in (m.meta or {}):
            row["nrp_quality"] = m.meta["quality"]
        if rows_key != b:
            rows, rows_key = TargetRows(t, b, smpl[b], args.dense_all, args.dense_sample, cache), b
        gt = p.ground_truth(s.n_original)
        row["nrp"] = scores(m.target, gt, smpl[a], smpl[b], rows)
        if not args.no_pyfm:
            t0 = time.perf_counter()
            try:
                T = pyfm_map(p.source, p.target)
                row["time_pyfm_s"] = time.perf_counter() - t0
                row["pyfm"] = scores(T, gt, smpl[a], smpl[b], rows)
            except Exception as exc:
                row["pyfm_error"] = f"{type(exc).__name__}: {exc}"
        per_pair.append(row)
        print(json.dumps({k: (round(v, 3) if isinstance(v, float) else v) for k, v in row.items()}), flush=True)
    summary: dict = {"n_pairs": len(per_pair), "dense_all": args.dense_all, "dense_sample": args.dense_sample}
    for meth in ("nrp", "pyfm"):
        done = [r for r in per_pair if meth in r]
        summary[f"n_failed_{meth}"] = sum(1 for r in per_pair if f"{meth}_error" in r)
        if done:
            for metric in ("dense", "smpl"):
                v = np.array([r[meth][metric] for r in done])
                summary[f"mean_{metric}_{meth}"] = float(np.mean(v))
                summary[f"max_{metric}_{meth}"] = float(np.max(v))
                summary[f"n_above_10_{metric}_{meth}"] = int(np.sum(v > 10))
            summary[f"median_time_{meth}_s"] = float(np.median([r[f"time_{meth}_s"] for r in done]))
    if "median_time_pyfm_s" in summary and "median_time_nrp_s" in summary:
        summary["ratio_time_nrp_over_pyfm"] = summary["median_time_nrp_s"] / summary["median_time_pyfm_s"]
    out = {
        "summary": summary,
        "pairs": per_pair,
        "wall_s": time.perf_counter() - t_start,
        "machine": {
            "platform": platform.platform(),
            "python": platform.python_version(),
            "cpu_count": os.cpu_count(),
            "load_average_at_end": os.getloadavg(),
        },
        "versions": versions(),
        "command": " ".join(sys.argv),
    }
    path = REPO / "benchmarks" / "results" / f"pairwise_shrec19{args.tag}.json"
    path.write_text(json.dumps(out, indent=1))
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()

"""Puzzle acceptance on partial_smal/train: each pair as a 2-piece puzzle, vs the pairwise
partial-to-partial mode on the same pairs (same run).

Usage: ``.venv/bin/python benchmarks/puzzle_smal.py [--every 10] [--limit N]``; writes
``benchmarks/results/puzzle_smal.json``. Errors: mean geodesic error on the target piece /
sqrt(target area) x 100 over the true overlap points that got a prediction; IoU of the
predicted vs true overlap on the source piece.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from benchmarks.bench_pairwise import data_dir  # noqa: E402
from nrp_core import datasets  # noqa: E402
from nrp_core.evaluate import GeodesicRows, evaluate_map  # noqa: E402
from nrp_core.match import match_shapes  # noqa: E402
from nrp_core.mesh import load_shape  # noqa: E402
from nrp_core.puzzle import solve_puzzle  # noqa: E402

DATA = data_dir()  # $NRP_DATA_DIR or shared/data beside the checkout; exits with a message when absent
OUT = Path(__file__).resolve().parent / "results"


def machine() -> dict:
    import scipy

    return {
        "platform": platform.platform(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "load_avg": os.getloadavg(),
    }


def score(pred: np.ndarray, gt: np.ndarray, target, rows=None) -> dict:
    r = evaluate_map(pred, gt, target, rows=rows)
    ov = r.get("overlap", {"iou": float("nan")})
    return {
        "mean_error_x100": 100 * r["mean_error"] if np.isfinite(r["mean_error"]) else None,
        "iou": ov["iou"],
        "matched": float((pred >= 0).mean()),
    }


def agg(rows: list[dict], key: str) -> dict:
    v = np.array([np.nan if r[key] is None else r[key] for r in rows], dtype=float)
    return {
        "mean": float(np.nanmean(v)) if np.isfinite(v).any() else None,
        "median": float(np.nanmedian(v)) if np.isfinite(v).any() else None,
        "n_missing": int(np.sum(~np.isfinite(v))),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--every", type=int, default=1)
    ap.add_argument("--limit", type=int, default=None)
    ap.add_argument("--no-baseline", action="store_true")
    a = ap.parse_args()
    pairs = datasets.dataset_pairs(DATA, "smal")[:: a.every][: a.limit]
    rows = []
    for n, p in enumerate(pairs):
        s, t = load_shape(p.source), load_shape(p.target)
        gt = p.ground_truth(s.n_original)
        gr = GeodesicRows(t)
        t0 = time.perf_counter()
        res = solve_puzzle([s, t])
        t_puz = time.perf_counter() - t0
        m = res.pairs.get((0, 1))
        pred = m.target if m is not None else np.full(s.n_original, -1)
        row = {"pair": p.name, "puzzle": score(pred, gt, t, gr), "puzzle_s": t_puz}
        if not a.no_baseline:
            t0 = time.perf_counter()
            b = match_shapes(s, t, mode="partial2partial")
            row["baseline"] = score(b.target, gt, t, gr)
            row["baseline_s"] = time.perf_counter() - t0
        rows.append(row)
        print(n, json.dumps(row), flush=True)
    out = {
        "benchmark": "puzzle_smal",
        "machine": machine(),
        "n_pairs": len(rows),
        "every": a.every,
        "puzzle": {k: agg([r["puzzle"] for r in rows], k) for k in ("mean_error_x100", "iou", "matched")},
        "puzzle_s_median": float(np.median([r["puzzle_s"] for r in rows])),
    }
    if not a.no_baseline:
        out["baseline_partial2partial"] = {
            k: agg([r["baseline"] for r in rows], k) for k in ("mean_error_x100", "iou", "matched")
        }
        out["baseline_s_median"] = float(np.median([r["baseline_s"] for r in rows]))
        out["time_ratio_puzzle_over_baseline"] = out["puzzle_s_median"] / max(out["baseline_s_median"], 1e-9)
    out["targets"] = {"mean_error_x100": "<= 8", "iou": ">= 0.75", "vs_baseline": "better"}
    out["rows"] = rows
    OUT.mkdir(exist_ok=True)
    (OUT / "puzzle_smal.json").write_text(json.dumps(out, indent=1))
    print(json.dumps({k: v for k, v in out.items() if k != "rows"}, indent=1))


if __name__ == "__main__":
    main()

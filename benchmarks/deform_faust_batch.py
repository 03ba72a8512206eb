"""A 100-pair deformation batch on FAUST_r (issue 10): which pairs move out of tolerance.

Pairs: for each of the 10 people, 10 pose pairs (i -> j) with the ground-truth maps
(BCICP .vts, written to a temporary folder, never into the repository). Runs
``nrp deform-batch`` with rigid alignment and a tolerance, and writes the report to
``benchmarks/results/deform_faust_batch.json``.

    NRP_DATA_DIR=../shared/data .venv/bin/python benchmarks/deform_faust_batch.py [--tolerance 0.25]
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


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--tolerance", type=float, default=0.25, help="model units (FAUST: metres)")
    ap.add_argument("--align", choices=["none", "rigid", "similarity"], default="rigid")
    ap.add_argument("--data", default=os.environ.get("NRP_DATA_DIR", str(REPO.parent / "shared" / "data")))
    args = ap.parse_args()
    from nrp_core.cli import main as nrp
    from nrp_core.datasets import bcicp_ground_truth
    from nrp_core.maps import Map
    from nrp_core.mesh import load_shape

    d = Path(args.data) / "faust_r_5k"
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        rows = ["id,map,source,target"]
        for person in range(10):
            for _ in range(10):
                i, j = rng.choice(10, 2, replace=False) + 10 * person
                a, b = f"tr_reg_{i:03d}", f"tr_reg_{j:03d}"
                n_a = load_shape(d / "off" / f"{a}.off").n_original
                gt = bcicp_ground_truth(d / "corres" / f"{a}.vts", d / "corres" / f"{b}.vts", n_a)
                mp = Path(tmp) / f"{a}__{b}.npz"
                Map(gt, (gt >= 0).astype(np.float32)).save(mp)
                rows.append(f"{a}__{b},{mp},{d / 'off' / (a + '.off')},{d / 'off' / (b + '.off')}")
        man = Path(tmp) / "batch.csv"
        man.write_text("\n".join(rows) + "\n")
        out = REPO / "benchmarks" / "results" / "deform_faust_batch.json"
        t0 = time.perf_counter()
        code = nrp(
            [
                "--quiet",
                "deform-batch",
                str(man),
                "--align",
                args.align,
                "--tolerance",
                str(args.tolerance),
                "-o",
                str(out),
            ]
        )
        wall = time.perf_counter() - t0
    rep = json.loads(out.read_text())
    rep["benchmark"] = {
        "command": " ".join(sys.argv),
        "exit_code": code,
        "wall_s": wall,
        "machine": {"platform": platform.platform(), "cpu_count": os.cpu_count()},
        "versions": {"numpy": np.__version__, "python": platform.python_version()},
    }
    for p in rep["pairs"]:  # keep the file small and free of temporary paths
        p.pop("map", None)
    # issue 10: near-isometric pose changes have small stretch (median relative edge change < 5%)
    med = np.array([p["edge_change"]["median"] for p in rep["pairs"] if p.get("status") == "ok"])
    rep["edge_change_per_pair_median"] = {
        "median_over_pairs": float(np.median(med)),
        "mean_over_pairs": float(np.mean(med)),
        "max_over_pairs": float(np.max(med)),
        "fraction_of_pairs_below_5pct": float(np.mean(med < 0.05)),
        "n_pairs": int(med.size),
    }
    rep["manifest"] = "(temporary)"
    out.write_text(json.dumps(rep, indent=1, default=float))
    ec = rep["edge_change_per_pair_median"]
    print(
        f"{rep['n_pairs']} pairs, {rep['n_out_of_tolerance']} out of tolerance {args.tolerance}, "
        f"{rep['n_errors']} errors, exit code {code}, {wall:.1f} s; median relative edge change: "
        f"{100 * ec['median_over_pairs']:.2f}% (median over pairs; {100 * ec['fraction_of_pairs_below_5pct']:.0f}% "
        f"of pairs below 5%, worst {100 * ec['max_over_pairs']:.2f}%)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

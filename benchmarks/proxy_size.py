"""Proxy size against accuracy on real 25-28k meshes (issue #26's TOSCA hi-res pairs).

The TOSCA hi-res cat and dog pairs of ``pairwise_scale.py`` (``tosca_hires_dev``, below the
proxy threshold, so ``resolution="auto"`` matches them as they are) are matched here four
ways in one run: at full resolution, and forced onto full-mode proxies of each size in
``--sizes`` (default 5000, 8000, 12000; ``match_shapes(resolution="proxy",
proxy_vertices=N)``). Beside them, the TOSCA_r 5k pair on its BCICP ground truth.

Error: x100 per sqrt(target area), geodesic, on 2000 random source vertices (identity
ground truth within a class; the same vertices for every way of matching a pair). Seconds:
wall time of ``match_shapes`` in this process, warm eigenbasis cache off (a fresh cache
folder per run).

    .venv/bin/python benchmarks/proxy_size.py            # ~10 min, one heavy job
    .venv/bin/python benchmarks/proxy_size.py --sizes --elastic-weight-vertices 5000 \
        -o benchmarks/results/proxy_size_elastic5000.json   # full resolution only, ~4 min

Writes ``benchmarks/results/proxy_size.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from benchmarks.result_file import run_context, write_result  # noqa: E402
from nrp_core import datasets  # noqa: E402
from nrp_core.evaluate import evaluate_map  # noqa: E402
from nrp_core.match import match_shapes  # noqa: E402
from nrp_core.mesh import load_shape  # noqa: E402

HIRES_PAIRS = ("cat0__cat1", "cat0__cat4", "dog0__dog1", "dog0__dog2")


def timed_match(src, tgt, cache: Path, **kw):
    """``(seconds, Map)`` of one full-mode match."""
    t0 = time.perf_counter()
    m = match_shapes(src, tgt, "full", cache=cache, **kw)
    return time.perf_counter() - t0, m


def pair_row(d: Path, name: str, sizes: list[int], work: Path, seed: int, **options) -> dict:
    """Every way of matching one hi-res pair, with the TOSCA_r 5k reference; ``options``:
    full-mode parameters for every match (``FullParams`` fields)."""
    a, b = name.split("__")
    src = load_shape(d / "tosca_hires_dev" / "meshes" / f"{a}.ply")
    tgt = load_shape(d / "tosca_hires_dev" / "meshes" / f"{b}.ply")
    gt = np.full(src.n_original, -1, dtype=np.int64)
    keep = np.random.default_rng(seed).choice(src.n_original, 2000, replace=False)
    gt[keep] = keep
    p5 = {p.name: p for p in datasets.dataset_pairs(d, "tosca")}[name]
    s5, t5 = load_shape(p5.source), load_shape(p5.target)
    sec5, m5 = timed_match(s5, t5, work / f"r5k_{name}", **options)
    err5 = 100 * evaluate_map(m5.target, p5.ground_truth(s5.n_original), t5)["mean_error"]
    row = {
        "pair": name,
        "vertices": [src.n_vertices, tgt.n_vertices],
        "tosca_r_5k": {"seconds": sec5, "error_x100": err5},
    }
    ways = [("full", {"resolution": "full"})] + [
        (f"proxy_{n}", {"resolution": "proxy", "proxy_vertices": n}) for n in sizes
    ]
    for tag, kw in ways:
        sec, m = timed_match(src, tgt, work / f"{tag}_{name}", **kw, **options)
        err = 100 * evaluate_map(m.target, gt, tgt)["mean_error"]
        row[tag] = {
            "seconds": sec,
            "error_x100": err,
            "ratio_to_tosca_r_5k": err / err5,
            "resolution": m.meta.get("resolution"),
            "quality": (m.meta.get("quality") or {}).get("quality"),
            "proxy_trials": m.meta.get("proxy_trials"),
        }
        print(f"{name} {tag}: {sec:.1f} s, error {err:.3f} ({err / err5:.2f}x TOSCA_r 5k {err5:.3f})", flush=True)
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="*", default=[5000, 8000, 12000])
    ap.add_argument("--pairs", nargs="+", default=list(HIRES_PAIRS), choices=HIRES_PAIRS)
    ap.add_argument(
        "--elastic-weight-vertices",
        type=int,
        default=None,
        help="FullParams.elastic_weight_vertices for every match (default: None, per-vertex weights)",
    )
    ap.add_argument("-o", "--output", default=str(REPO / "benchmarks" / "results" / "proxy_size.json"))
    args = ap.parse_args(argv)
    d = datasets.find_shared_data()
    if d is None:
        raise SystemExit("shared data not found: set NRP_DATA_DIR")
    work = Path(tempfile.mkdtemp(prefix="nrp_proxy_size_"))
    options = {} if args.elastic_weight_vertices is None else {"elastic_weight_vertices": args.elastic_weight_vertices}
    rows = [pair_row(d, name, args.sizes, work, seed=i, **options) for i, name in enumerate(args.pairs)]
    tags = ["full"] + [f"proxy_{n}" for n in args.sizes]
    summary = {
        tag: {
            "max_ratio_to_tosca_r_5k": max(r[tag]["ratio_to_tosca_r_5k"] for r in rows),
            "mean_error_x100": float(np.mean([r[tag]["error_x100"] for r in rows])),
            "total_seconds": float(sum(r[tag]["seconds"] for r in rows)),
        }
        for tag in tags
    }
    doc = {
        "benchmark": "proxy_size",
        "options": options,
        "pairs": rows,
        "summary": summary,
        **run_context(),
    }
    write_result(args.output, doc)
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Benchmark of ``nrp batch`` on FAUST_r (5k-vertex scans): speed-up 2 vs 1 local workers, and
throughput (scans per minute) of scans against one reference.

    .venv/bin/python benchmarks/bench_batch.py                 # acceptance: 200 pairs (hours)
    .venv/bin/python benchmarks/bench_batch.py --pairs 6 --check 2 --scans 4
    .venv/bin/python benchmarks/bench_batch.py --skip-speedup --scans 20 --model MODEL.npz

Part 1 (speed-up): the first ``--pairs`` pairs of ``faust_r_5k/test_pairs.txt`` run as one batch
with 1 worker and again with 2 workers, same run, each from a cold per-shape cache of its own;
the baseline is the 1-worker run and the ratio is ``wall(1) / wall(2)``. Every map of the
2-worker run is compared with the 1-worker run, and the first ``--check`` pairs with a direct
in-process call of what ``nrp match`` runs (``load_shape`` + ``match_shapes``, default options).
Part 2 (throughput): ``--scans`` scans against the reference ``tr_reg_000`` with 2 workers
(the reference's eigenbasis is computed once and shared through the cache). The learned
matcher is timed when ``--model`` names a trained model. The machine is shared: the load average
is recorded before and after every run, with ``worker_occupancy`` (sum of job times / (wall x
workers): 1.0 = no worker ever idle) and the workers' CPU seconds per job (a CPU-bound job
costs the same CPU with 1 or 2 workers; when the wall-clock ratio stays far below 2 while
these hold, other load on the machine took the cores). Writes ``benchmarks/results/batch.json``.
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

from nrp_core.batch import read_manifest, read_summary, run_batch  # noqa: E402
from nrp_core.datasets import find_shared_data  # noqa: E402
from nrp_core.maps import Map  # noqa: E402


def data_dir() -> Path:
    d = find_shared_data("faust_r_5k")
    if d is None:
        raise SystemExit("faust_r_5k not found: set NRP_DATA_DIR to the shared data folder")
    return d / "faust_r_5k"


def versions() -> dict:
    out = {"python": platform.python_version()}
    for name in ("numpy", "scipy", "trimesh", "igl", "distributed", "threadpoolctl"):
        try:
            mod = __import__(name)
            out[name] = getattr(mod, "__version__", "?")
        except Exception:
            out[name] = None
    return out


def loadavg() -> list[float] | None:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return None


def write_manifest(path: Path, pairs: list[tuple[Path, Path]]) -> Path:
    path.write_text("".join(json.dumps({"source": str(a), "target": str(b)}) + "\n" for a, b in pairs))
    return path


def timed_batch(manifest: Path, out: Path, workers: int, cache: Path) -> dict:
    jobs = read_manifest(manifest)
    la0 = loadavg()
    c0 = os.times()
    t0 = time.perf_counter()
    rep = run_batch(jobs, out, workers=workers, cache_dir=cache, progress=True)
    wall = time.perf_counter() - t0
    c1 = os.times()  # the pool has been shut down and waited for: its CPU time is in children_*
    rows = read_summary(out / "summary.csv")
    busy = sum(float(r["total_s"]) for r in rows if r["total_s"])
    cpu = (c1.children_user - c0.children_user) + (c1.children_system - c0.children_system)
    return {
        "workers": workers,
        "wall_s": round(wall, 3),
        "jobs": rep["jobs"],
        "ok": rep["ok"],
        "errors": rep["errors"],
        "jobs_per_min": round(60.0 * rep["ran"] / wall, 3),
        "median_job_match_s": round(float(np.median([float(r["match_s"]) for r in rows if r["match_s"]])), 3),
        "worker_occupancy": round(busy / (wall * workers), 3),
        "workers_cpu_s": round(cpu, 2),
        "workers_cpu_s_per_job": round(cpu / max(rep["ran"], 1), 2),
        "loadavg_before": la0,
        "loadavg_after": loadavg(),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=200, help="FAUST_r test pairs for the speed-up part")
    ap.add_argument("--check", type=int, default=None, help="pairs also checked against a direct call (default: all)")
    ap.add_argument("--scans", type=int, default=20, help="scans against one reference for the throughput part")
    ap.add_argument("--model", default=None, help="a trained model (nrp train) for the learned throughput")
    ap.add_argument("--skip-speedup", action="store_true", help="only the throughput part")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results" / "batch.json"))
    args = ap.parse_args()
    d = data_dir()
    pairs = [tuple(line.split()) for line in (d / "test_pairs.txt").read_text().splitlines() if line.strip()][
        : args.pairs
    ]
    pairs = [(d / "off" / f"{a}.off", d / "off" / f"{b}.off") for a, b in pairs]
    work = Path(tempfile.mkdtemp(prefix="nrp-bench-batch-"))
    result: dict = {
        "benchmark": "batch",
        "machine": {"platform": platform.platform(), "cpu_count": os.cpu_count(), "processor": platform.processor()},
        "versions": versions(),
        "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "dataset": "faust_r_5k (FAUST_r, ~5000 vertices per scan)",
        "matcher_options": "defaults (mode auto)",
    }

    # -- part 1: 1 vs 2 workers, same run -----------------------------------------------------
    if not args.skip_speedup:
        speedup(args, pairs, work, result)
    throughput(args, d, work, result)
    result["finished_utc"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if args.skip_speedup and out.exists():  # keep the speed-up part of an earlier run
        old = json.loads(out.read_text())
        if "speedup" in old:
            result["speedup"] = old["speedup"]
    out.write_text(json.dumps(result, indent=1))
    print(
        json.dumps(
            {
                "speedup": result.get("speedup", {}).get("ratio_wall_1_over_2"),
                "scans_per_min": {
                    k: (v["scans_per_min"] if isinstance(v, dict) else v) for k, v in result["throughput"].items()
                },
            }
        )
    )


def speedup(args, pairs, work: Path, result: dict) -> None:
    man = write_manifest(work / "pairs.jsonl", pairs)
    runs = {}
    for w in (1, 2):
        print(f"--- {len(pairs)} pairs, {w} worker(s)", file=sys.stderr)
        runs[w] = timed_batch(man, work / f"out{w}", w, work / f"cache{w}")
    jobs = read_manifest(man)
    same_12 = 0
    for j in jobs:
        a, b = (
            Map.load(work / "out1" / "maps" / f"{j.job_id}.npz"),
            Map.load(work / "out2" / "maps" / f"{j.job_id}.npz"),
        )
        same_12 += int(np.array_equal(a.target, b.target) and np.array_equal(a.confidence, b.confidence))
    from nrp_core.match import match_shapes
    from nrp_core.mesh import load_shape

    n_check = len(jobs) if args.check is None else min(args.check, len(jobs))
    same_direct, same_direct_1, mismatches = 0, 0, []
    for j in jobs[:n_check]:  # what 'nrp match SOURCE TARGET' computes, in this process (a cold cache of its own)
        ref = match_shapes(load_shape(j.source), load_shape(j.target), "auto", cache=work / "cache_direct")
        m = Map.load(work / "out2" / "maps" / f"{j.job_id}.npz")
        m1 = Map.load(work / "out1" / "maps" / f"{j.job_id}.npz")
        ok = np.array_equal(m.target, ref.target) and np.array_equal(m.confidence, ref.confidence)
        same_direct += int(ok)
        same_direct_1 += int(np.array_equal(m1.target, ref.target) and np.array_equal(m1.confidence, ref.confidence))
        if not ok:
            mismatches.append(
                {
                    "job": j.job_id,
                    "map_equal_fraction": float((m.target == ref.target).mean()),
                    "confidence_max_abs_diff": float(np.abs(m.confidence - ref.confidence).max()),
                }
            )
    result["speedup"] = {
        "pairs": len(pairs),
        "baseline": runs[1],
        "candidate": runs[2],
        "ratio_wall_1_over_2": round(runs[1]["wall_s"] / runs[2]["wall_s"], 3),
        "target_ratio": 1.7,
        "identical_1_vs_2_workers": f"{same_12}/{len(jobs)}",
        "identical_to_direct_match_shapes": f"{same_direct}/{n_check}",
        "identical_to_direct_match_shapes_1_worker_run": f"{same_direct_1}/{n_check}",
        "mismatches": mismatches,
        "code": "run from a frozen copy of the working tree (other engineers edit it meanwhile)",
        "note": "each configuration from its own cold per-shape cache; 1 worker uses cores/1 BLAS threads, "
        "2 workers use cores/2 each (the nrp batch defaults)",
    }


def throughput(args, d: Path, work: Path, result: dict) -> None:
    """Part 2: scans per minute against one reference, 2 workers, each from a cold cache
    (per-scan features included): axiomatic matching, and the learned model when given."""
    ref = d / "off" / "tr_reg_000.off"
    scans = [p for p in sorted((d / "off").glob("*.off")) if p != ref][: args.scans]
    man2 = write_manifest(work / "scans.jsonl", [(s, ref) for s in scans])
    print(f"--- {len(scans)} scans vs one reference, 2 workers", file=sys.stderr)
    tp = timed_batch(man2, work / "out_ref", 2, work / "cache_ref")
    result["throughput"] = {
        "axiomatic": {**tp, "scans": len(scans), "scans_per_min": tp["jobs_per_min"], "reference": ref.name}
    }
    if args.model:
        man3 = write_manifest(work / "scans_model.jsonl", [(s, Path(args.model).resolve()) for s in scans])
        print(f"--- {len(scans)} scans vs the model {args.model}, 2 workers", file=sys.stderr)
        tl = timed_batch(man3, work / "out_model", 2, work / "cache_model")
        result["throughput"]["learned"] = {
            **tl,
            "scans": len(scans),
            "scans_per_min": tl["jobs_per_min"],
            "model": Path(args.model).name,
        }
    else:
        result["throughput"]["learned"] = "not measured: pass --model MODEL.npz (a model from nrp train)"


if __name__ == "__main__":
    main()

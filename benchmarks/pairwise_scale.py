"""Artist-resolution pairs (issue #26): ``nrp match`` end to end at 100k and 1M vertices per
mesh against one plain ``eigsh(k=100)`` and the same pair at 5k, plus TOSCA hi-res pairs
against their TOSCA_r 5k counterparts.

Pairs: FAUST_r test pairs (``--pairs``, default 0 5 11; the 1M pair from the first only), each mesh subdivided (midpoint subdivision, 3 levels for 100k,
4 for 1M) and decimated back (``igl.decimate``) independently, so the two meshes are
tessellated differently, as in ``pairwise_large.py``. Both are written as binary PLY.

Timed: the ``nrp match SOURCE TARGET -o OUT.npz --mode full`` command in a child process
(interpreter start, reading, proxies, matching, lifting, writing), cold cache (after one
untimed warm-up run that fills numba's compiled-kernel cache), once per
pair, with its peak resident memory (the child's own ``VmHWM``, written at its exit:
``benchmarks/child_memory.py``). Beside it, in the same run, per pair: one
``scipy.sparse.linalg.eigsh(L, k=100, M, sigma=-1e-8)`` of the 100k source (cotangent
Laplacian and Voronoi mass built beforehand, untimed), and the original 5k pair the same way.

Error (x100 per sqrt(target area)): every large map is read at the ORIGINAL 5k vertices:
an original source vertex takes the nearest large source vertex, its image, and the
original target vertex nearest that image; the geodesic error to the ground truth is
measured on the original target, exactly as for the 5k map (same quantisation).

TOSCA hi-res (``tosca_hires_dev``, 25-28k vertices, identity ground truth): pairs also in
TOSCA_r's test pairs, matched with the default resolution, error on 2000 random source
vertices; beside each, the TOSCA_r 5k pair's error on its BCICP ground truth.

    .venv/bin/python benchmarks/pairwise_scale.py            # ~12 min, one heavy job

Writes ``benchmarks/results/pairwise_scale.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from benchmarks.child_memory import NRP_WITH_PEAK  # noqa: E402
from benchmarks.pairwise_large import remesh  # noqa: E402
from benchmarks.result_file import run_context, write_result  # noqa: E402
from nrp_core import datasets  # noqa: E402
from nrp_core.evaluate import evaluate_map  # noqa: E402
from nrp_core.maps import Map  # noqa: E402
from nrp_core.mesh import load_shape  # noqa: E402

LEVELS = {"100k": (3, 200_000), "1M": (4, 2_000_000)}
HIRES_PAIRS = ("cat0__cat1", "cat0__cat4", "dog0__dog1", "dog0__dog2")


def write_ply(path: Path, V: np.ndarray, F: np.ndarray) -> None:
    import trimesh

    trimesh.Trimesh(V, F, process=False).export(path)


def timed_cli(src: Path, tgt: Path, out: Path, cache: Path) -> tuple[float, float, Map]:
    """``(seconds, peak_rss_GB, map)`` of one ``nrp match`` child process with a cold cache
    (the ``nrp`` command's code run by ``python -c``, reporting its own peak)."""
    env = dict(os.environ, NRP_CACHE_DIR=str(cache))
    peak = out.with_suffix(".peak_kb")
    cmd = [
        sys.executable,
        "-c",
        NRP_WITH_PEAK,
        str(peak),
        "match",
        str(src),
        str(tgt),
        "-o",
        str(out),
        "--mode",
        "full",
    ]
    t0 = time.perf_counter()
    code = subprocess.call(cmd, env=env)
    sec = time.perf_counter() - t0
    if code != 0:
        raise SystemExit(f"nrp match failed ({code}) on {src.name}")
    return sec, int(peak.read_text()) * 1e3 / 1e9, Map.load(out)


def timed_eigsh(path: Path) -> float:
    import igl
    import scipy.sparse.linalg as sla

    s = load_shape(path)
    L = -igl.cotmatrix(s.vertices, s.faces)
    M = igl.massmatrix(s.vertices, s.faces, igl.MASSMATRIX_TYPE_VORONOI)
    t0 = time.perf_counter()
    sla.eigsh(L, k=100, M=M, sigma=-1e-8)
    return time.perf_counter() - t0


def error_at_original(m: Map, src_large, tgt_large, Va0, Vb0, gt0, target5k) -> float:
    """Mean error x100 of a large map read at the original 5k vertices (module doc)."""
    j = src_large.internal_to_original[cKDTree(src_large.vertices).query(Va0)[1]]
    img = m.target[j]
    t_int = tgt_large.original_to_internal[np.maximum(img, 0)]
    pred = np.where(img >= 0, cKDTree(Vb0).query(tgt_large.vertices[t_int])[1], -1)
    return 100 * evaluate_map(pred, gt0, target5k)["mean_error"]


def hires_rows(d: Path, work: Path) -> list[dict]:
    from nrp_core.match import match_shapes

    tosca = {p.name: p for p in datasets.dataset_pairs(d, "tosca")}
    rows = []
    rng = np.random.default_rng(0)
    for name in HIRES_PAIRS:
        a, b = name.split("__")
        src = load_shape(d / "tosca_hires_dev" / "meshes" / f"{a}.ply")
        tgt = load_shape(d / "tosca_hires_dev" / "meshes" / f"{b}.ply")
        t0 = time.perf_counter()
        m = match_shapes(src, tgt, "full", cache=work / f"hires_{name}")
        sec = time.perf_counter() - t0
        gt = np.full(src.n_original, -1, dtype=np.int64)
        keep = rng.choice(src.n_original, 2000, replace=False)
        gt[keep] = keep  # identity within a class
        err = 100 * evaluate_map(m.target, gt, tgt)["mean_error"]
        p5 = tosca[name]
        s5, t5 = load_shape(p5.source), load_shape(p5.target)
        t1 = time.perf_counter()
        m5 = match_shapes(s5, t5, "full", cache=work / f"r5k_{name}")
        sec5 = time.perf_counter() - t1
        err5 = 100 * evaluate_map(m5.target, p5.ground_truth(s5.n_original), t5)["mean_error"]
        row = {
            "pair": name,
            "vertices": [src.n_vertices, tgt.n_vertices],
            "resolution": m.meta.get("resolution"),
            "error_hires_x100": err,
            "error_tosca_r_5k_x100": err5,
            "ratio": err / err5,
            "seconds_hires": sec,
            "seconds_5k": sec5,
        }
        print(json.dumps(row), flush=True)
        rows.append(row)
    return rows


def build_pair(pair, work: Path, tags) -> tuple[dict, dict, tuple]:
    """The pair's large meshes as PLY files ``{tag: (A, B)}``, build seconds, and the
    original meshes ``(Va0, Vb0, s5, t5, gt0)``."""
    import trimesh

    ma = trimesh.load(pair.source, process=False, maintain_order=True)
    mb = trimesh.load(pair.target, process=False, maintain_order=True)
    Va0, Vb0 = np.asarray(ma.vertices, dtype=np.float64), np.asarray(mb.vertices, dtype=np.float64)
    s5, t5 = load_shape(pair.source), load_shape(pair.target)
    files, build_s = {"5k": (pair.source, pair.target)}, {}
    for tag in tags:
        levels, n_faces = LEVELS[tag]
        t0 = time.perf_counter()
        A, B = work / f"{pair.name}_A_{tag}.ply", work / f"{pair.name}_B_{tag}.ply"
        write_ply(A, *remesh(Va0, np.asarray(ma.faces), n_faces, levels))
        write_ply(B, *remesh(Vb0, np.asarray(mb.faces), int(n_faces * 1.02), levels))
        files[tag] = (A, B)
        build_s[tag] = time.perf_counter() - t0
    return files, build_s, (Va0, Vb0, s5, t5, pair.ground_truth(s5.n_original))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--pairs", type=int, nargs="+", default=[0, 5, 11], help="indices into faust_r test_pairs.txt")
    ap.add_argument("--skip-1m", action="store_true", help="no 1M pair (it is made from the first pair)")
    ap.add_argument("--skip-hires", action="store_true")
    ap.add_argument("-o", "--output", default=str(REPO / "benchmarks" / "results" / "pairwise_scale.json"))
    args = ap.parse_args(argv)
    d = datasets.find_shared_data()
    if d is None:
        raise SystemExit("shared data not found: set NRP_DATA_DIR")
    work = Path(tempfile.mkdtemp(prefix="nrp_scale_"))
    first_pair = datasets.dataset_pairs(d, "faust")[args.pairs[0]]
    timed_cli(first_pair.source, first_pair.target, work / "warm.npz", work / "cache_warm")  # compiled kernels cached
    rows = []
    for i, index in enumerate(args.pairs):
        pair = datasets.dataset_pairs(d, "faust")[index]
        tags = ["100k"] + ([] if (i > 0 or args.skip_1m) else ["1M"])
        files, build_s, (Va0, Vb0, s5, t5, gt0) = build_pair(pair, work, tags)
        row = {"pair": pair.name, "build_s": build_s, "eigsh_100k_s": timed_eigsh(files["100k"][0])}
        print(f"{pair.name}: eigsh(k=100) of the 100k source {row['eigsh_100k_s']:.1f} s", flush=True)
        for tag in ["5k", *tags]:
            src, tgt = files[tag]
            sec, gb, m = timed_cli(src, tgt, work / f"map_{tag}.npz", work / f"cache_{pair.name}_{tag}")
            if tag == "5k":
                err = 100 * evaluate_map(m.target, gt0, t5)["mean_error"]
            else:
                err = error_at_original(m, load_shape(src), load_shape(tgt), Va0, Vb0, gt0, t5)
            row[tag] = {
                "seconds": sec,
                "peak_rss_GB": gb,
                "error_x100": err,
                "vertices": [int(m.meta.get("n_source", 0)), int(m.meta.get("n_target", 0))],
                "quality": (m.meta.get("quality") or {}).get("quality"),
                "resolution": m.meta.get("resolution"),
                "proxy_trials": m.meta.get("proxy_trials"),
            }
            print(f"  {tag}: {sec:.1f} s, peak {gb:.2f} GB, error {err:.3f}", flush=True)
        row["ratio_100k_over_eigsh"] = row["100k"]["seconds"] / row["eigsh_100k_s"]
        row["error_ratio_100k_over_5k"] = row["100k"]["error_x100"] / row["5k"]["error_x100"]
        if "1M" in row:
            row["ratio_1M_over_100k"] = row["1M"]["seconds"] / row["100k"]["seconds"]
            row["error_ratio_1M_over_5k"] = row["1M"]["error_x100"] / row["5k"]["error_x100"]
        rows.append(row)
    hires = [] if args.skip_hires else hires_rows(d, work)
    first = rows[0]
    checks = {
        "100k_at_most_1.5x_eigsh_every_pair": all(r["ratio_100k_over_eigsh"] <= 1.5 for r in rows),
        "100k_error_within_10pct_of_5k_every_pair": all(r["error_ratio_100k_over_5k"] <= 1.1 for r in rows),
    }
    if "1M" in first:
        checks["1M_peak_at_most_6GB"] = first["1M"]["peak_rss_GB"] <= 6.0
        checks["1M_at_most_10x_100k"] = first["ratio_1M_over_100k"] <= 10.0
    if hires:
        checks["hires_within_10pct_of_tosca_r"] = all(h["ratio"] <= 1.1 for h in hires)
    doc = {
        "benchmark": "pairwise_scale",
        "pairs": rows,
        "summary": {
            "median_ratio_100k_over_eigsh": statistics.median(r["ratio_100k_over_eigsh"] for r in rows),
            "error_x100_5k": [r["5k"]["error_x100"] for r in rows],
            "error_x100_100k": [r["100k"]["error_x100"] for r in rows],
            "mean_error_ratio_100k_over_5k": statistics.mean(r["error_ratio_100k_over_5k"] for r in rows),
        },
        "hires": hires,
        "checks": checks,
        **run_context(),
    }
    write_result(args.output, doc)
    print(json.dumps({k: doc[k] for k in ("summary", "checks")}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

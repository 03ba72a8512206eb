"""Benchmark: SHOT descriptors (radius 0.05 sqrt(area), 352-d) at ~7k / 29k / 115k vertices.

Run: ``/work/venv/bin/python benchmarks/bench_shot.py [--quick] [--repeats N]``
Writes ``benchmarks/results/shot.json``.

Meshes: ``../shared/data/pyfm_cat_lion/cat-00.off`` (7207 vertices, read by path, never
copied) and its midpoint subdivisions (28822, 115282), as in the field notes. When the
data is absent, bumpy icospheres of similar sizes are used instead (recorded).

Per size, in the same run:

- ``numba``: :func:`nrp_core.descriptors.shot.shot` with ``backend='numba'`` on all
  vertices (median of ``repeats``; the one-off JIT compile / cache load is timed apart);
- ``numpy``: ``backend='numpy'`` (all vertices at 7k; an evenly spaced subset of
  ``numpy_subset`` vertices above, timed per vertex);
- baseline ``reference``: the straightforward per-vertex, per-neighbour Python
  implementation (``_shot_reference.reference_shot``) on a small subset, per vertex.

Ratios = reference us/vertex / implementation us/vertex. Also: mean neighbours per
vertex, agreement numba vs numpy (rows within 1e-9), the numpy path's peak traced
memory on the subset, the machine's load average (the box is shared, timings are noisy).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
import tracemalloc
from importlib.metadata import version
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from nrp_core.descriptors import _shot_numba  # noqa: E402
from nrp_core.descriptors._shot_geometry import area_weighted_normals  # noqa: E402
from nrp_core.descriptors._shot_reference import reference_shot  # noqa: E402
from nrp_core.descriptors.shot import shot  # noqa: E402

OUT = ROOT / "benchmarks" / "results" / "shot.json"
RADIUS = 0.05


def meshes(levels):
    import trimesh

    from conftest import shared_data_dir

    d = shared_data_dir()
    path = d / "pyfm_cat_lion" / "cat-00.off" if d else None
    if path is not None and path.is_file():
        m = trimesh.load(str(path), process=False, maintain_order=True)
        v, f = np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64)
        source = "cat-00.off (+ midpoint subdivision)"
        for lev in range(max(levels) + 1):
            if lev in levels:
                yield source, v, f
            v, f = trimesh.remesh.subdivide(v, f)
    else:
        from conftest import icosphere

        for lev in levels:
            v, f = icosphere(5 + lev)  # 10k / 41k / 164k
            u = v * (1 + 0.1 * np.sin(4 * v[:, [0]]) * np.cos(3 * v[:, [1]]))
            yield "bumpy icosphere (shared data absent)", u, f


def timed(fn, repeats):
    """Median wall seconds, all wall runs, the last result, median CPU seconds (all threads)."""
    ts, cpu = [], []
    out = None
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        ts.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    timed.cpu = statistics.median(cpu)
    return statistics.median(ts), ts, out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="7k only, 1 repeat")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--numpy-subset", type=int, default=4000)
    args = ap.parse_args()
    levels = [0] if args.quick else [0, 1, 2]
    repeats = 1 if args.quick else args.repeats
    ref_counts = {0: 24, 1: 8, 2: 3}

    result = {
        "benchmark": "shot",
        "machine": {"platform": platform.platform(), "python": platform.python_version(), "cpu_count": os.cpu_count(),
                    "loadavg_start": os.getloadavg()},
        "versions": {p: version(p) for p in ("numpy", "scipy", "numba") if _has(p)},
        "params": {"radius_rel_sqrt_area": RADIUS, "n_bins": 10, "double_volumes": True, "repeats": repeats},
        "numba_available": _shot_numba.available(),
        "sizes": [],
    }
    if _shot_numba.available():
        t = time.perf_counter()
        from conftest import icosphere

        v0, f0 = icosphere(2)
        shot(v0, f0, backend="numba")
        result["numba_compile_or_cache_load_s"] = time.perf_counter() - t

    for lev, (source, v, f) in zip(levels, meshes(levels)):
        n = len(v)
        row = {"vertices": n, "mesh": source}
        print(f"--- {n} vertices", flush=True)
        if _shot_numba.available():
            med, ts, (d_nb, info) = timed(lambda: shot(v, f, radius=RADIUS, backend="numba", return_info=True), repeats)
            row["numba"] = {"median_s": med, "runs_s": ts, "us_per_vertex": 1e6 * med / n,
                            "cpu_us_per_vertex_all_threads": 1e6 * timed.cpu / n}
            row["mean_neighbors"] = info.mean_neighbors
            row["zero_rows"] = int(info.zero_rows.size)
            print(f"numba  {1e6 * med / n:8.1f} us/vertex  (cpu {1e6 * timed.cpu / n:.1f}; {info.mean_neighbors:.0f} neighbours)", flush=True)
        sub = np.arange(n) if n <= args.numpy_subset * 2 else np.linspace(0, n - 1, args.numpy_subset).astype(np.int64)
        med, ts, (d_np, info_np) = timed(lambda: shot(v, f, radius=RADIUS, backend="numpy", indices=sub, return_info=True), repeats)
        row["numpy"] = {"median_s": med, "runs_s": ts, "vertices_timed": len(sub), "us_per_vertex": 1e6 * med / len(sub),
                        "cpu_us_per_vertex": 1e6 * timed.cpu / len(sub)}
        row.setdefault("mean_neighbors", info_np.mean_neighbors)
        print(f"numpy  {1e6 * med / len(sub):8.1f} us/vertex  (cpu {1e6 * timed.cpu / len(sub):.1f}; on {len(sub)} vertices)", flush=True)
        tracemalloc.start()
        shot(v, f, radius=RADIUS, backend="numpy", indices=sub[: min(len(sub), 2000)])
        row["numpy"]["peak_traced_MB_2000_vertices"] = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
        if _shot_numba.available():
            diff = np.abs(d_nb[sub] - d_np).max(axis=1)
            row["numba_vs_numpy_rows_within_1e-9"] = float((diff < 1e-9).mean())

        k = ref_counts[lev]
        ridx = np.linspace(0, n - 1, k).astype(np.int64)
        area = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum()
        nrm = area_weighted_normals(v, f)
        med, ts, d_ref = timed(lambda: reference_shot(v, nrm, RADIUS * np.sqrt(area), indices=ridx), 1)
        ref_us = 1e6 * med / k
        row["baseline_reference"] = {"what": "per-vertex, per-neighbour Python loop (_shot_reference)", "vertices_timed": k,
                                     "us_per_vertex": ref_us, "cpu_us_per_vertex": 1e6 * timed.cpu / k,
                                     "max_abs_diff_vs_numpy": float(np.abs(d_ref - shot(v, f, radius=RADIUS, backend="numpy", indices=ridx)).max())}
        print(f"ref    {ref_us:8.1f} us/vertex  (on {k} vertices)", flush=True)
        row["ratio_reference_over_numpy"] = ref_us / row["numpy"]["us_per_vertex"]
        if "numba" in row:
            row["ratio_reference_over_numba"] = ref_us / row["numba"]["us_per_vertex"]
            row["meets_100us_target"] = row["numba"]["us_per_vertex"] <= 100.0
        result["sizes"].append(row)
    result["machine"]["loadavg_end"] = os.getloadavg()
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(result, indent=2))
    print(f"wrote {OUT}")
    return 0


def _has(p):
    try:
        version(p)
        return True
    except Exception:
        return False


if __name__ == "__main__":
    raise SystemExit(main())

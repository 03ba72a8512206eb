"""Benchmark: heat-method geodesics, local geodesic discs, and scipy Dijkstra baselines.

Run: ``.venv/bin/python benchmarks/bench_geodesics.py [--quick]``
Writes ``benchmarks/results/geodesics.json``.

Every measurement runs in a fresh subprocess (so peak RSS, ``ru_maxrss``, belongs to
that measurement alone). Meshes are bumpy tori generated here (no external data).

- heat: solver setup (median of ``repeats``) and per-source solve time (median over
  sources) at 5k / 25k / 100k vertices; baseline in the same run: scipy ``dijkstra``
  from one source on the edge graph (full, no limit). Ratio = heat / dijkstra.
- discs (radius 0.1 sqrt(area), all vertices as centres) at 25k / 100k: wall time and
  peak RSS of :func:`nrp_core.geodesics.geodesic_discs`; baselines in the same run:
  (a) per-source full ``dijkstra`` on the shortcut graph, timed on a sample of sources
  and extrapolated to all ``n`` sources, (b) ``dijkstra(indices=chunk, limit=radius)``
  (dense ``chunk x n`` float64 rows, sparsified per chunk), timed and RSS-measured on
  one chunk and extrapolated; its dense ``n x n`` float64 memory if done in one call is
  reported as ``8 n^2`` bytes.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def bumpy_torus(n_target: int, major: float = 1.0, minor: float = 0.4, bump: float = 0.06):
    """Closed bumpy torus with about ``n_target`` vertices: ``(V (n,3) float64, F (m,3) int64)``.

    A regular ``nu x nv`` grid (nu / nv ~ major / minor, near-isotropic triangles)
    displaced along the tube normal by ``bump * sin(5u) sin(3v)``.
    """
    nv = max(8, int(round(np.sqrt(n_target * minor / major))))
    nu = max(8, int(round(n_target / nv)))
    uu, vv = np.meshgrid(
        np.linspace(0, 2 * np.pi, nu, endpoint=False), np.linspace(0, 2 * np.pi, nv, endpoint=False), indexing="ij"
    )
    rr = minor + bump * np.sin(5 * uu) * np.sin(3 * vv)
    V = np.stack(
        [
            ((major + rr * np.cos(vv)) * np.cos(uu)).ravel(),
            ((major + rr * np.cos(vv)) * np.sin(uu)).ravel(),
            (rr * np.sin(vv)).ravel(),
        ],
        1,
    )
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a = (i * nv + j).ravel()
    b = (((i + 1) % nu) * nv + j).ravel()
    c = (((i + 1) % nu) * nv + (j + 1) % nv).ravel()
    d = (i * nv + (j + 1) % nv).ravel()
    F = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]).astype(np.int64)
    return V, F


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


def _shape(n: int):
    from nrp_core.mesh import make_shape

    V, F = bumpy_torus(n)
    return make_shape(V, F, f"torus{n}")


# ---------------------------------------------------------------------- workers
def work_heat(n: int, n_sources: int, repeats: int) -> dict:
    from scipy.sparse.csgraph import dijkstra

    from nrp_core.geodesics import edge_graph
    from nrp_core.geodesics.heat import HeatGeodesics

    s = _shape(n)
    setup = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        solver = HeatGeodesics(s)
        setup.append(time.perf_counter() - t0)
    rng = np.random.default_rng(0)
    src = rng.choice(s.n_vertices, size=n_sources, replace=False)
    per = []
    for v in src:
        t0 = time.perf_counter()
        solver.distances(int(v))
        per.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    solver.distances_many(src)
    many = (time.perf_counter() - t0) / n_sources
    g = edge_graph(s, shortcuts=False)
    base = []
    for v in src:
        t0 = time.perf_counter()
        dijkstra(g, directed=False, indices=int(v))
        base.append(time.perf_counter() - t0)
    return {
        "n_vertices": s.n_vertices,
        "setup_s_median": float(np.median(setup)),
        "per_source_s_median": float(np.median(per)),
        "distances_many_per_source_s": many,
        "baseline_dijkstra_edge_graph_per_source_s_median": float(np.median(base)),
        "ratio_heat_per_source_over_dijkstra": float(np.median(per) / np.median(base)),
        "n_sources": n_sources,
        "setup_repeats": repeats,
        "peak_rss_mb": _rss_mb(),
    }


def work_discs(n: int) -> dict:
    from nrp_core.geodesics import geodesic_discs

    s = _shape(n)
    r = 0.1 * s.sqrt_area
    rss0 = _rss_mb()
    t0 = time.perf_counter()
    discs = geodesic_discs(s, r)
    t = time.perf_counter() - t0
    sizes = discs.sizes()
    return {
        "n_vertices": s.n_vertices,
        "radius_over_sqrt_area": 0.1,
        "time_s": t,
        "peak_rss_mb": _rss_mb(),
        "rss_before_mb": rss0,
        "stored_mb": discs.nbytes / 2**20,
        "pairs": discs.nnz,
        "bytes_per_pair": discs.nbytes / discs.nnz,
        "mean_disc_size": float(sizes.mean()),
        "mean_disc_fraction": float(sizes.mean() / s.n_vertices),
    }


def work_dijkstra_full(n: int, n_sources: int) -> dict:
    from scipy.sparse.csgraph import dijkstra

    from nrp_core.geodesics import edge_graph

    s = _shape(n)
    g = edge_graph(s)
    src = np.random.default_rng(1).choice(s.n_vertices, size=n_sources, replace=False)
    ts = []
    for v in src:
        t0 = time.perf_counter()
        dijkstra(g, directed=False, indices=int(v))
        ts.append(time.perf_counter() - t0)
    med = float(np.median(ts))
    return {
        "n_vertices": s.n_vertices,
        "per_source_s_median": med,
        "n_sources": n_sources,
        "extrapolated_all_sources_s": med * s.n_vertices,
        "peak_rss_mb": _rss_mb(),
    }


def work_dijkstra_limit(n: int, chunk: int) -> dict:
    from scipy.sparse.csgraph import dijkstra

    from nrp_core.geodesics import edge_graph

    s = _shape(n)
    g = edge_graph(s)
    r = 0.1 * s.sqrt_area
    rss0 = _rss_mb()
    src = np.arange(chunk)
    t0 = time.perf_counter()
    d = dijkstra(g, directed=False, indices=src, limit=r)  # dense (chunk, n) float64
    rows, cols = np.nonzero(d <= r)
    vals = d[rows, cols].astype(np.float32)
    t = time.perf_counter() - t0
    del d
    return {
        "n_vertices": s.n_vertices,
        "chunk": chunk,
        "chunk_time_s": t,
        "extrapolated_all_sources_s": t * s.n_vertices / chunk,
        "peak_rss_mb": _rss_mb(),
        "rss_before_mb": rss0,
        "dense_chunk_mb": chunk * s.n_vertices * 8 / 2**20,
        "dense_all_rows_gb": 8.0 * s.n_vertices**2 / 2**30,
        "pairs_in_chunk": int(vals.size),
    }


WORKERS = {
    "heat": work_heat,
    "discs": work_discs,
    "dijkstra_full": work_dijkstra_full,
    "dijkstra_limit": work_dijkstra_limit,
}


def run_worker(kind: str, **kw) -> dict:
    """Run one measurement in a fresh interpreter and return its JSON result."""
    cmd = [sys.executable, __file__, "--worker", kind, json.dumps(kw)]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=3600)
    if out.returncode != 0:
        raise RuntimeError(f"worker {kind} {kw} failed:\n{out.stderr}")
    res = json.loads(out.stdout.strip().splitlines()[-1])
    print(f"  {kind} {kw}: {res}", file=sys.stderr, flush=True)
    return res


def versions() -> dict:
    import igl
    import scipy

    out = {"python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__}
    try:
        from importlib.metadata import version

        out["libigl"] = version("libigl")
    except Exception:  # pragma: no cover
        out["libigl"] = getattr(igl, "__version__", "unknown")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--worker", nargs=2, metavar=("KIND", "JSON"), help=argparse.SUPPRESS)
    ap.add_argument("--quick", action="store_true", help="5k/25k only (no 100k), for a smoke run")
    ap.add_argument("-o", "--output", default=str(REPO / "benchmarks" / "results" / "geodesics.json"))
    args = ap.parse_args()
    if args.worker:
        kind, kw = args.worker
        print(json.dumps(WORKERS[kind](**json.loads(kw))))
        return

    heat_sizes = [5_000, 25_000] if args.quick else [5_000, 25_000, 100_000]
    disc_sizes = [25_000] if args.quick else [25_000, 100_000]
    t_start = time.time()
    result: dict = {
        "benchmark": "geodesics",
        "machine": {"platform": platform.platform(), "processor": platform.processor(), "cpu_count": os.cpu_count()},
        "versions": versions(),
        "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "mesh": "bumpy torus (benchmarks/bench_geodesics.py::bumpy_torus)",
        "heat": [],
        "discs": [],
    }
    for n in heat_sizes:
        result["heat"].append(
            run_worker("heat", n=n, n_sources=20 if n <= 25_000 else 8, repeats=3 if n <= 25_000 else 2)
        )
    for n in disc_sizes:
        entry = {"ours": run_worker("discs", n=n)}
        entry["baseline_dijkstra_full_per_source"] = run_worker(
            "dijkstra_full", n=n, n_sources=20 if n <= 25_000 else 8
        )
        entry["baseline_dijkstra_limit_dense_rows"] = run_worker("dijkstra_limit", n=n, chunk=1000)
        ours = entry["ours"]
        entry["ratio_time_ours_over_full_dijkstra"] = (
            ours["time_s"] / entry["baseline_dijkstra_full_per_source"]["extrapolated_all_sources_s"]
        )
        entry["ratio_time_ours_over_limit_dijkstra"] = (
            ours["time_s"] / entry["baseline_dijkstra_limit_dense_rows"]["extrapolated_all_sources_s"]
        )
        entry["memory_target_2gb_met"] = bool(ours["peak_rss_mb"] <= 2048)
        result["discs"].append(entry)
    result["total_wall_s"] = time.time() - t_start
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps(result, indent=2))
    os.replace(tmp, out)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()

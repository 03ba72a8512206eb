"""A ~50k-vertex full pair end to end (issue #11's large-mesh speed figure), with its accuracy.

The shared data holds no full pair that large, so one is made from a FAUST_r test pair:
each mesh is subdivided twice (midpoint subdivision, 4x faces each time, ~80k vertices) and
decimated back to ``--faces`` faces (igl.decimate, default 100k faces, ~50k vertices).
The two meshes are then differently tessellated, as real scans are. Ground truth: each
new source vertex takes its nearest original source vertex, that vertex's ground truth
through the ``.vts`` files, and the new target vertex nearest to it. That quantisation
puts a floor of about half an original edge (~0.5 x100) under the measured error.

Timed end to end: ``load_shape`` of the two OFF files + ``match_shapes(mode="full")``
(eigenbases, descriptors, map, refinement) with a cold cache, median of ``--repeats``
runs (each in a fresh cache folder). Beside it, in the same run: the original 5k pair,
the same way, as the baseline the ratio is taken against.

    .venv/bin/python benchmarks/pairwise_large.py            # ~2-4 min

Writes ``benchmarks/results/pairwise_large.json``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from benchmarks.result_file import run_context, write_result  # noqa: E402
from nrp_core import datasets  # noqa: E402
from nrp_core.evaluate import evaluate_map  # noqa: E402
from nrp_core.mesh import load_shape  # noqa: E402
from nrp_core.mesh.decimate import manifold_faces  # noqa: E402
from nrp_core.mesh.subdivide import subdivided  # noqa: E402


def write_off(path: Path, V: np.ndarray, F: np.ndarray) -> None:
    with open(path, "w") as fh:
        fh.write(f"OFF\n{len(V)} {len(F)} 0\n")
        np.savetxt(fh, V, fmt="%.7f")
        np.savetxt(fh, np.hstack([np.full((len(F), 1), 3), F]), fmt="%d")


def remesh(V: np.ndarray, F: np.ndarray, n_faces: int, levels: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """``levels`` midpoint subdivisions (``(V, F)`` float64/int64), then edge-collapse decimation to ``n_faces`` faces."""
    import igl

    # not igl.upsample, and igl.decimate without the non-manifold faces: on such edges (some FAUST
    # meshes have them) libigl writes out of bounds
    U, G = subdivided(V, F, levels)
    G = manifold_faces(G)
    W, H = igl.decimate(np.asfortranarray(U), np.asfortranarray(G, dtype=np.int32), int(n_faces))[:2]
    if len(H) > 1.01 * n_faces:
        raise SystemExit(f"igl.decimate stopped at {len(H)} faces (asked {n_faces})")
    return np.asarray(W, dtype=np.float64), np.asarray(H, dtype=np.int64)


def timed_match(src: Path, tgt: Path, cache_root: Path, tag: str):
    from nrp_core.match import match_shapes

    t0 = time.perf_counter()
    s, t = load_shape(src), load_shape(tgt)
    m = match_shapes(s, t, "full", cache=cache_root / tag)  # cold cache per run
    return time.perf_counter() - t0, s, t, m


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--pair", type=int, default=0, help="index into faust_r test_pairs.txt (default 0)")
    ap.add_argument("--faces", type=int, default=100_000)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--eval", type=int, default=1000, help="source vertices evaluated on the large pair")
    ap.add_argument("-o", "--output", default=str(REPO / "benchmarks" / "results" / "pairwise_large.json"))
    args = ap.parse_args(argv)
    d = datasets.find_shared_data()
    if d is None:
        raise SystemExit("shared data not found: set NRP_DATA_DIR")
    pair = datasets.dataset_pairs(d, "faust")[args.pair]
    import trimesh

    ma = trimesh.load(pair.source, process=False, maintain_order=True)
    mb = trimesh.load(pair.target, process=False, maintain_order=True)
    Va0, Vb0 = np.asarray(ma.vertices, dtype=np.float64), np.asarray(mb.vertices, dtype=np.float64)
    gt0 = pair.ground_truth(len(Va0))  # original source vertex -> original target vertex, -1 none
    tmp = Path(tempfile.mkdtemp(prefix="nrp_large_"))
    t_build = time.perf_counter()
    Va, Fa = remesh(Va0, np.asarray(ma.faces), args.faces)
    Vb, Fb = remesh(Vb0, np.asarray(mb.faces), args.faces)
    t_build = time.perf_counter() - t_build
    write_off(tmp / "A.off", Va, Fa)
    write_off(tmp / "B.off", Vb, Fb)
    # ground truth for the large pair through the original vertices
    g = gt0[cKDTree(Va0).query(Va)[1]]
    okg = g >= 0
    gt_large = np.where(okg, cKDTree(Vb).query(Vb0[np.maximum(g, 0)])[1], -1).astype(np.int64)
    rng = np.random.default_rng(0)
    keep = np.zeros(len(Va), dtype=bool)
    keep[rng.choice(np.flatnonzero(okg), min(args.eval, int(okg.sum())), replace=False)] = True
    gt_eval = np.where(keep, gt_large, -1)

    runs = {"large": [], "5k": []}
    res = {}
    for r in range(args.repeats):
        for tag, (src, tgt) in (("5k", (pair.source, pair.target)), ("large", (tmp / "A.off", tmp / "B.off"))):
            sec, s, t, m = timed_match(src, tgt, tmp, f"cache_{tag}_{r}")
            runs[tag].append(sec)
            print(f"{tag} run {r}: {sec:.1f} s ({s.n_vertices} -> {t.n_vertices} vertices)", flush=True)
            if r == 0:
                res[tag] = (s, t, m)
    out_acc = {}
    for tag, (s, t, m) in res.items():
        gt = gt_eval if tag == "large" else gt0
        ev = evaluate_map(m.target, gt, t)
        out_acc[tag] = {
            "mean_error_x100": 100 * ev["mean_error"],
            "median_error_x100": 100 * ev["median_error"],
            "n_evaluated": ev["n_evaluated"],
            "n_source": s.n_vertices,
            "n_target": t.n_vertices,
        }
        print(tag, json.dumps(out_acc[tag]), flush=True)
    med = {k: statistics.median(v) for k, v in runs.items()}
    doc = {
        "benchmark": "pairwise_large",
        "pair": pair.name,
        "faces": args.faces,
        "build_s": t_build,
        "times_s": runs,
        "median_s": med,
        "ratio_large_over_5k": med["large"] / med["5k"],
        "accuracy": out_acc,
        "target_s": 60.0,
        "accept": bool(med["large"] <= 60.0),
        "gt_note": "large-pair ground truth through the nearest original vertices (floor ~0.5 x100)",
        **run_context(("numpy", "scipy", "igl")),
    }
    write_result(args.output, doc)
    print(json.dumps({k: doc[k] for k in ("median_s", "ratio_large_over_5k", "accuracy", "accept")}), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Benchmark: how isometric the sample poses are, and how long generating them takes.

Run: ``.venv/bin/python benchmarks/bench_sample_scenes.py [--repeats 3] [--full]``
Writes ``benchmarks/results/sample_scenes.json``.

Isometry (committed set ``sample_scenes/data``): for every ordered pair of full poses of
a body, 16 x 300 sampled vertex pairs, heat-method geodesics on both meshes through the
ground truth; relative change ``|d_A - d_B| / d_A`` over pairs with ``d_A > 0.05
sqrt(area)``: mean, median, 95th percentile. Two same-run references split that figure:

- *meshing floor*: two independent meshings of the **same** pose (no deformation): what
  the heat method and the meshing alone contribute;
- *deformation only*: the same mesh at rest and posed (no remeshing): what the skinning
  alone contributes.

Speed: ``generate(size=small)`` wall time, median over ``repeats``; the same-run
baseline is one marching-cubes meshing of the creature's rest surface (the basic step;
a set needs 13 creature and 3 hand meshings), and the ratio set / baseline.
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

from nrp_core.geodesics import heat_geodesics  # noqa: E402
from nrp_core.maps import Map  # noqa: E402
from nrp_core.mesh import load_shape, make_shape  # noqa: E402

DATA = REPO / "sample_scenes" / "data"


def distortion(a, b, gt, seed=0, n_src=16, n_tgt=300) -> np.ndarray:
    rng = np.random.default_rng(seed)
    ok = np.flatnonzero(gt >= 0)
    src, tgt = rng.choice(ok, n_src, replace=False), rng.choice(ok, n_tgt, replace=False)
    ha, hb = heat_geodesics(a), heat_geodesics(b)
    da = np.stack([ha.distances(np.array([s]))[tgt] for s in src])
    db = np.stack([hb.distances(np.array([gt[s]]))[gt[tgt]] for s in src])
    far = da > 0.05 * a.sqrt_area
    return np.abs(da - db)[far] / da[far]


def summary(rel: np.ndarray) -> dict:
    return {
        "mean": float(rel.mean()),
        "median": float(np.median(rel)),
        "p95": float(np.percentile(rel, 95)),
        "pairs": int(rel.size),
    }


def isometry() -> dict:
    from sample_scenes.creatures import Creature, Hand
    from sample_scenes.generate import _rng, posed_mesh
    from sample_scenes.pieces import ground_truth

    out: dict = {}
    for body, n in (("Creature", 4), ("Hand", 3)):
        sub = body.lower()
        shapes = [load_shape(DATA / f"{sub}/{body}_pose{i}.ply") for i in range(n)]
        per_pair = {}
        for i in range(n):
            for j in range(n):
                if i != j:
                    gt = Map.load(DATA / f"gt/{body}_pose{i}__{body}_pose{j}.npz").target
                    per_pair[f"{i}->{j}"] = summary(distortion(shapes[i], shapes[j], gt))
        b = Creature() if body == "Creature" else Hand()
        pose = b.sample_pose(_rng(11, 1))
        m1 = posed_mesh(b, pose, _rng(11, 2), "small", "m1")
        m2 = posed_mesh(b, pose, _rng(11, 3), "small", "m2")
        floor = distortion(make_shape(m1.vertices, m1.faces), make_shape(m2.vertices, m2.faces), ground_truth(m1, m2))
        deform = distortion(make_shape(m1.rest, m1.faces), make_shape(m1.vertices, m1.faces), np.arange(m1.n_vertices))
        means = [v["mean"] for v in per_pair.values()]
        out[body] = {
            "pose_pairs": per_pair,
            "mean_over_pairs": float(np.mean(means)),
            "worst_pair_mean": float(np.max(means)),
            "meshing_floor_same_pose": summary(floor),
            "deformation_only_same_mesh": summary(deform),
        }
    return out


def speed(repeats: int, full: bool) -> dict:
    from sample_scenes.creatures import Creature
    from sample_scenes.generate import generate
    from sample_scenes.remesh import mesh_rest_surface

    body = Creature()
    base, gen = [], []
    for r in range(repeats):
        t = time.perf_counter()
        mesh_rest_surface(body.model, body.spacing_small, np.random.default_rng(r))
        base.append(time.perf_counter() - t)
        with tempfile.TemporaryDirectory() as d:
            t = time.perf_counter()
            generate(d, seed=0, size="small")
            gen.append(time.perf_counter() - t)
    res = {
        "generate_small_s": float(np.median(gen)),
        "baseline_one_creature_meshing_s": float(np.median(base)),
        "ratio": float(np.median(gen) / np.median(base)),
        "repeats": repeats,
    }
    if full:
        with tempfile.TemporaryDirectory() as d:
            t = time.perf_counter()
            idx = generate(d, seed=0, size="full")
            res["generate_full_s_single_run"] = time.perf_counter() - t
            res["full_vertices"] = {
                k: v["vertices"]
                for k, v in idx["meshes"].items()
                if "_pose" in k and "partial" not in k and "scan" not in k
            }
            res["full_bytes"] = int(sum(p.stat().st_size for p in Path(d).rglob("*") if p.is_file()))
    return res


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--full", action="store_true", help="also time one --size full generation")
    args = ap.parse_args()
    import igl
    import scipy

    result = {
        "benchmark": "sample_scenes",
        "machine": {"platform": platform.platform(), "python": platform.python_version(), "cpu_count": os.cpu_count()},
        "versions": {
            "numpy": np.__version__,
            "scipy": scipy.__version__,
            "libigl": getattr(igl, "__version__", "unknown"),
        },
        "isometry": isometry(),
        "speed": speed(args.repeats, args.full),
    }
    out = REPO / "benchmarks" / "results" / "sample_scenes.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1) + "\n")
    iso = result["isometry"]
    for body, r in iso.items():
        print(
            f"{body}: mean rel. geodesic change over pose pairs {r['mean_over_pairs']:.4f} (worst pair {r['worst_pair_mean']:.4f}); "
            f"meshing floor {r['meshing_floor_same_pose']['mean']:.4f}; deformation only {r['deformation_only_same_mesh']['mean']:.4f}"
        )
    s = result["speed"]
    print(
        f"generate small: {s['generate_small_s']:.2f} s (baseline one meshing {s['baseline_one_creature_meshing_s']:.2f} s, ratio {s['ratio']:.1f})"
    )
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

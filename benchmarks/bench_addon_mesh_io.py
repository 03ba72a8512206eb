"""Speed of the add-on's Blender <-> numpy I/O (nrp_addon.mesh_io) on a large grid mesh.

    .venv/bin/python benchmarks/bench_addon_mesh_io.py [--n 400] [--repeats 5]

Reads a mesh (world-space positions + triangles) and writes the four nrp attributes,
with the add-on's fast path (generic attribute API, exact float32/int32 buffers), and,
as the same-run baseline, the common path (``vertices.foreach_get("co")`` into float64,
``polygons``' vertices, and attribute writes from float64/int64 buffers). Medians over
repeats; writes benchmarks/results/addon_mesh_io.json with the ratios.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from importlib.metadata import version
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests"))

import bpy  # noqa: E402
import numpy as np  # noqa: E402
from blender_helpers import add_mesh, fresh_scene  # noqa: E402

from nrp_addon import mesh_io  # noqa: E402

OUT = REPO / "benchmarks" / "results" / "addon_mesh_io.json"


def grid(n: int):
    x, y = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    V = np.stack([x.ravel(), y.ravel(), 0.1 * np.sin(6 * x.ravel()) * np.cos(5 * y.ravel())], axis=1)
    i = (np.arange(n - 1)[None, :] + n * np.arange(n - 1)[:, None]).ravel()
    F = np.concatenate([np.stack([i, i + 1, i + n], 1), np.stack([i + 1, i + n + 1, i + n], 1)])
    return V, F


def baseline_read(ob):
    me = ob.data
    co = np.empty(len(me.vertices) * 3, np.float64)
    me.vertices.foreach_get("co", co)
    tri = np.empty(len(me.polygons) * 3, np.int64)
    me.polygons.foreach_get("vertices", tri)  # triangles only here
    M = np.array(ob.matrix_world)
    return co.reshape(-1, 3) @ M[:3, :3].T + M[:3, 3], tri.reshape(-1, 3)


def baseline_write(ob, res):
    me = ob.data
    for name, values in (
        ("nrp_color", res["color"]),
        ("nrp_match", res["match"]),
        ("nrp_confidence", res["confidence"]),
        ("nrp_part", res["part"]),
    ):
        dt, dom, key, _, _ = mesh_io.NRP_ATTRIBUTES[name]
        a = me.attributes.get(name) or me.attributes.new(name, dt, dom)
        arr = np.asarray(values)
        arr = arr.astype(np.float64) if arr.dtype.kind == "f" else arr.astype(np.int64)
        a.data.foreach_set(key, arr.ravel())
    me.update()


def med(fn, repeats):
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=400, help="grid side (n*n vertices)")
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    fresh_scene()
    V, F = grid(a.n)
    ob = add_mesh("Grid", V, F, active=True)
    nv = len(V)
    res = dict(
        color=np.random.default_rng(0).random((nv, 4)).astype(np.float32),
        match=np.arange(nv),
        confidence=np.ones(nv, np.float32),
        part=np.zeros(nv, np.int64),
    )
    dg = bpy.context.evaluated_depsgraph_get()
    fast_read = med(lambda: mesh_io.read_object(ob, dg), a.repeats)
    base_read = med(lambda: baseline_read(ob), a.repeats)
    fast_write = med(lambda: mesh_io.write_results(ob, partner="x", method="bench", **res), a.repeats)
    base_write = med(lambda: baseline_write(ob, res), a.repeats)
    out = {
        "benchmark": "addon_mesh_io",
        "vertices": nv,
        "triangles": len(F),
        "repeats": a.repeats,
        "machine": {"platform": platform.platform(), "cpu_count": os.cpu_count(), "python": platform.python_version()},
        "versions": {p: version(p) for p in ("numpy", "bpy")},
        "read": {
            "nrp_s": round(fast_read, 4),
            "baseline_s": round(base_read, 4),
            "ratio_baseline_over_nrp": round(base_read / fast_read, 2),
            "baseline": "vertices.foreach_get('co') float64 + polygons.foreach_get('vertices')",
        },
        "write": {
            "nrp_s": round(fast_write, 4),
            "baseline_s": round(base_write, 4),
            "ratio_baseline_over_nrp": round(base_write / fast_write, 2),
            "baseline": "attribute foreach_set from float64/int64 buffers",
        },
    }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(out, indent=1))
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The add-on at artist resolution: Match, then Transfer Colours and Transfer Edit, at 5k and 1M vertices.

    .venv/bin/python benchmarks/addon_scale.py [--sizes 5k 1M]

In a real ``bpy`` scene, one FAUST_r test pair (``faust_r`` pair 0: the reference
``tr_reg_007`` active, ``tr_reg_002`` matched to it). "1M" is each mesh subdivided four
times and decimated to 2M triangles independently, as in ``pairwise_scale.py``. Each step
runs as the modal operator runs it (``addon_modal.drive_task``: read on the main thread,
computed in a worker process or thread, polled every 0.1 s, applied):

1. Match (full mode, cold cache);
2. Transfer Colours: a smooth colour field of the reference's positions, surface precision;
3. Transfer Edit: a shape key moving the reference along its normals by a smooth height field,
   arriving as a shape key.

Accuracy is read at the original 5k vertices of the matched mesh (the large vertex nearest
each one; ground truth from the pair's ``.vts`` files): the colour error is the mean absolute
RGB difference from the field at the true counterpart; the edit error the mean absolute
difference between the moved distance and the height at the true counterpart, over the mean
height; the map error the mean geodesic error (x100, of sqrt area) of ``nrp_match`` read the
same way, at the reference's 5k vertex nearest each matched large vertex. The 5k run is the same-run baseline: ratios 1M / 5k.

Reported per step: seconds (read, compute, apply), the longest progress gap, and the peak
resident memory of the Blender process and of its worker processes (``getrusage``).
Writes ``benchmarks/results/addon_scale.json``. Run it alone on the machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import sys
import tempfile
import time
from importlib.metadata import version
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests"))

import numpy as np  # noqa: E402
from blender_helpers import add_mesh, fresh_scene, select  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

from benchmarks.addon_modal import drive_task  # noqa: E402
from benchmarks.pairwise_large import remesh  # noqa: E402
from nrp_addon.tasks.core_call import CacheChoice  # noqa: E402
from nrp_addon.tasks.fields import ColorsTask  # noqa: E402
from nrp_addon.tasks.match import MatchTask  # noqa: E402
from nrp_addon.tasks.shape_keys import EditTask  # noqa: E402
from nrp_core import datasets  # noqa: E402
from nrp_core.evaluate import evaluate_map  # noqa: E402
from nrp_core.mesh import load_shape  # noqa: E402

OUT = REPO / "benchmarks" / "results" / "addon_scale.json"
SIZES = {"5k": None, "1M": (4, 2_000_000)}


def colour_field(P: np.ndarray, lo: np.ndarray, span: float) -> np.ndarray:
    """``(n, 4)`` RGBA in [0.1, 0.9]: a smooth function of positions ``P (n, 3)`` (model units)."""
    x = (P - lo) / span
    rgb = 0.5 + 0.4 * np.stack([np.sin(5 * x[:, 0]), np.cos(4 * x[:, 1]), np.sin(3 * x[:, 2] + 3 * x[:, 1])], 1)
    return np.concatenate([rgb, np.ones((len(P), 1))], axis=1)


def height_field(P: np.ndarray, lo: np.ndarray, span: float) -> np.ndarray:
    """``(n,)`` heights in model units, between 0.2% and 1% of ``span``: smooth in ``P``."""
    x = (P - lo) / span
    return span * (0.006 + 0.004 * np.sin(4 * x[:, 1]) * np.cos(3 * x[:, 0]))


def pair_meshes(size: str):
    """``(pair, [(name, V, F) source, target], (V5k source, V5k target))``."""
    root = datasets.find_shared_data()
    if root is None:
        raise SystemExit("the shared data (faust_r_5k) was not found. Fix: set NRP_DATA_DIR to the data folder.")
    pair = datasets.dataset_pairs(root, "faust")[0]
    meshes, small = [], []
    for i, path in enumerate((pair.source, pair.target)):
        s = load_shape(path)
        V, F = np.asarray(s.vertices, np.float64), np.asarray(s.faces, np.int64)
        small.append(V)
        if SIZES[size] is not None:
            levels, faces = SIZES[size]
            V, F = remesh(V, F if i == 0 else F[:, [1, 2, 0]], int(faces * (1 + 0.02 * i)), levels=levels)
        meshes.append((path.stem, V, F))
    return pair, meshes, small


def read_colours(ob, name: str) -> np.ndarray:
    a = ob.data.color_attributes[name]
    buf = np.empty(len(a.data) * 4, np.float32)
    a.data.foreach_get("color", buf)
    return buf.reshape(-1, 4).astype(np.float64)


def read_key(ob, key: str) -> np.ndarray:
    kb = ob.data.shape_keys.key_blocks[key]
    buf = np.empty(len(ob.data.vertices) * 3, np.float32)
    kb.data.foreach_get("co", buf)
    return buf.reshape(-1, 3).astype(np.float64)


def peak_rss_gb(run: dict) -> dict:
    """The Blender process's peak so far and the worker process's own (``VmHWM`` sampled every
    poll; ``getrusage(RUSAGE_CHILDREN)`` would report the Blender process's peak at the spawn)."""
    return {
        "blender_process": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6,
        "worker": run.get("worker_peak_GB"),
    }


def step_row(run: dict) -> dict:
    return {
        "seconds": run["seconds"] + sum(run["steps_s"].values()),
        "read_s": run["steps_s"]["read"],
        "compute_s": run["seconds"],
        "apply_s": run["steps_s"]["apply"],
        "max_progress_gap_s": run["max_progress_gap_s"],
        "max_hitch_s": run["max_hitch_s"],
        "peak_rss_GB": peak_rss_gb(run),
        "timeline": run["timeline"],
    }


def run_size(size: str, cache: str) -> dict:
    pair, meshes, (Vs5, Vt5) = pair_meshes(size)
    fresh_scene()
    t0 = time.perf_counter()
    obs = [add_mesh(name, V, F) for name, V, F in meshes]
    build_s = time.perf_counter() - t0
    matched, ref = obs
    select(obs, active=ref)
    out = {"vertices": [len(V) for _, V, _ in meshes], "scene_build_s": build_s}
    out["match"] = step_row(drive_task(MatchTask(mode="full", cache=CacheChoice(cache)), True))
    print(f"{size} match: {out['match']['seconds']:.1f} s", flush=True)

    Vr = np.asarray(meshes[1][1], np.float64)
    lo, span = Vr.min(axis=0), float(np.ptp(Vr, axis=0).max())
    a = ref.data.color_attributes.new("Col", "FLOAT_COLOR", "POINT")
    a.data.foreach_set("color", np.ascontiguousarray(colour_field(Vr, lo, span), np.float32).ravel())
    ref.data.color_attributes.active_color = a
    out["colours"] = step_row(drive_task(ColorsTask(precision="surface", color_name="Col"), True))
    print(f"{size} colours: {out['colours']['seconds']:.1f} s", flush=True)

    normals = np.empty(len(Vr) * 3, np.float32)
    ref.data.vertices.foreach_get("normal", normals)
    normals = normals.reshape(-1, 3).astype(np.float64)
    ref.shape_key_add(name="Basis", from_mix=False)
    kb = ref.shape_key_add(name="Bump", from_mix=False)
    kb.data.foreach_set("co", (Vr + height_field(Vr, lo, span)[:, None] * normals).astype(np.float32).ravel())
    ref.active_shape_key_index = 1
    out["edit"] = step_row(drive_task(EditTask(precision="surface", shape_key="Bump", output="SHAPE_KEY"), True))
    print(f"{size} edit: {out['edit']['seconds']:.1f} s", flush=True)

    # accuracy at the original 5k vertices of the matched mesh
    gt = pair.ground_truth(len(Vs5))
    keep = np.flatnonzero(gt >= 0)
    at = cKDTree(np.asarray(meshes[0][1])).query(Vs5[keep])[1]  # large vertex nearest each 5k vertex
    truth_pos = Vt5[gt[keep]]
    got_col = read_colours(matched, "Col")[at, :3]
    want_col = colour_field(truth_pos, lo, span)[:, :3]
    moved = np.linalg.norm(read_key(matched, "Bump") - read_key(matched, "Basis"), axis=1)[at]
    want_h = height_field(truth_pos, lo, span)
    match = np.empty(len(matched.data.vertices), np.int32)
    matched.data.attributes["nrp_match"].data.foreach_get("value", match)
    img = match[at].astype(np.int64)
    pred = np.full(len(Vs5), -1, dtype=np.int64)
    pred[keep] = np.where(img >= 0, cKDTree(Vt5).query(Vr[np.maximum(img, 0)])[1], -1)
    out["map_error_x100"] = 100 * evaluate_map(pred, gt, load_shape(pair.target))["mean_error"]
    out["colour_error"] = float(np.abs(got_col - want_col).mean())
    out["edit_error"] = float(np.abs(moved - want_h).mean() / want_h.mean())
    out["evaluated_vertices"] = int(len(keep))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", nargs="+", default=["5k", "1M"], choices=list(SIZES))
    ap.add_argument("-o", "--output", default=str(OUT))
    args = ap.parse_args(argv)
    result = {
        "benchmark": "addon_scale",
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "python": platform.python_version()},
        "versions": {p: version(p) for p in ("numpy", "scipy", "bpy")},
        "sizes": {},
    }
    for size in args.sizes:
        with tempfile.TemporaryDirectory() as cache:
            result["sizes"][size] = run_size(size, cache)
        print(json.dumps({size: result["sizes"][size]}, indent=1), flush=True)
    sz = result["sizes"]
    if "5k" in sz and "1M" in sz:
        result["ratios_1M_over_5k"] = {
            "map_error": sz["1M"]["map_error_x100"] / sz["5k"]["map_error_x100"],
            "colour_error": sz["1M"]["colour_error"] / sz["5k"]["colour_error"],
            "edit_error": sz["1M"]["edit_error"] / sz["5k"]["edit_error"],
            **{f"{k}_seconds": sz["1M"][k]["seconds"] / sz["5k"][k]["seconds"] for k in ("match", "colours", "edit")},
        }
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)
    Path(args.output).write_text(json.dumps(result, indent=1))
    print("wrote", args.output)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

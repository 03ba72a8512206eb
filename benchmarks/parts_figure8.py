"""Seed Figure 8 rebuilt on TOSCA_r (and horses, FAUST_r hands): acceptance runs of ``nrp parts``.

Usage::

    .venv/bin/python benchmarks/parts_figure8.py [centaur|horse|faust|speed60k|all] [--n-crop N]
        [--no-auto] [--out DIR] [--param NAME=VALUE ...]

``--no-auto`` skips the ``--auto`` run (quick experiments); ``--out DIR`` writes the
JSON there instead of ``benchmarks/results`` (experiments that must not overwrite the
recorded results); ``--param`` passes a :class:`~nrp_core.parts.params.PartsParams` field
(repeatable; values parsed as Python literals).

Acceptance records (each writes ``benchmarks/results/parts_<name>[_crop<N>].json`` with the
command inside): ``all`` (centaur, horse, faust; ~7 min wall at load 9 on the 2-core
machine, each collection a K = 2N run and an ``--auto`` run), ``centaur --n-crop 594``
(Tam et al. 2014's query size on the real 6-centaur scene, ~2 min) and ``speed60k`` (Tam et al. 2014's
sizes: 594-vertex query, 60k-vertex scene, K = 12, ~2 min at load 9).

Per run: target = all meshes of the collection as one scene, query = a back-right leg
(centaur3 / the first horse) or right hand (FAUST tr_reg_000-like first shape)
cropped by :mod:`benchmarks.parts_data` (deterministic, documented there), K = 2 x
#meshes. Each part is judged with the BCICP ground truth: true positive when the
predicted vertex lies within 0.05 sqrt(area) (edge-graph geodesic) of the truth, both
for the same limb (``.vts``) and the mirrored one (``.sym.vts``). Also ``--auto``.
Writes ``benchmarks/results/parts_<name>.json`` with the per-stage timings (Tam et al.
2014, Table 1), machine and versions. Baseline for the timing ratio: Tam et al. 2014's reported
Figure 8 total (86 s, MATLAB, 4-core i7), scaled by scene size is NOT attempted: the
ratio is against the 30 s budget on this machine.
"""

from __future__ import annotations

import ast
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import scipy
from scipy.sparse.csgraph import dijkstra

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from parts_data import crop, gt_from_source, hand_seeds, hoof_seeds, load_tosca  # noqa: E402

from benchmarks.bench_pairwise import data_dir  # noqa: E402
from nrp_core.geodesics import edge_graph  # noqa: E402
from nrp_core.parts import find_parts  # noqa: E402

DATA = data_dir()  # $NRP_DATA_DIR or shared/data beside the checkout; exits with a message when absent
OUT = Path(__file__).resolve().parent / "results"

# name: (dataset, source mesh, scene meshes, seed function, seed key, crop size)
COLLECTIONS = {
    "centaur": ("tosca_r_5k_iso", "centaur3", [f"centaur{i}" for i in range(6)], hoof_seeds, "back_right", 300),
    "horse": (
        "tosca_r_5k_iso",
        "horse0",
        ["horse0", "horse5", "horse6", "horse7", "horse10", "horse14", "horse15", "horse17"],
        hoof_seeds,
        "back_right",
        300,
    ),
    # the whole hand up to the wrist (what a user selects): 440 vertices nearest the tip
    # (geodesic radius ~0.18 m on tr_reg_000, 439 vertices; 150 was only the fingers)
    "faust": ("faust_r_5k", "tr_reg_000", [f"tr_reg_{10 * i:03d}" for i in range(10)], hand_seeds, "hand_high_x", 440),
    # Tam et al. 2014's Table 1 sizes for Figure 8 (594-vertex query, 60k-vertex scene): the six
    # centaurs twice (12 meshes, 60,000 vertices) and a 594-vertex crop (leg and hip)
    "speed60k": ("tosca_r_5k_iso", "centaur3", [f"centaur{i}" for i in range(6)] * 2, hoof_seeds, "back_right", 594),
}


def true_positive_rates(res, part, names, src, sel, targets, n_src, dataset):
    """(TP same limb, TP mirrored limb) of one part over query vertices with truth and a match,
    then the same two as shares of all query vertices with truth (matched or not)."""
    ti = int(res.target_index[part])
    tgt = targets[ti]
    out, share = [], []
    for sym in (False, True):
        gt = gt_from_source(DATA, src, names[ti], n_src, sym, dataset)[sel]
        # maps and truth hold ORIGINAL ids; geodesics run on internal ids (a mesh loaded
        # with duplicate or loose vertices has fewer internal vertices than original ones)
        o2i = tgt.original_to_internal
        m = np.where(res.maps[part] >= 0, o2i[np.maximum(res.maps[part], 0)], -1)
        gt = np.where(gt >= 0, o2i[np.maximum(gt, 0)], -1)
        ok = (m >= 0) & (gt >= 0)
        if not ok.any():
            out.append(0.0)
            share.append(0.0)
            continue
        u = np.unique(gt[ok])
        d = dijkstra(edge_graph(tgt), indices=u)
        e = d[np.searchsorted(u, gt[ok]), m[ok]] / tgt.sqrt_area
        out.append(float((e <= 0.05).mean()))
        share.append(float((e <= 0.05).sum() / max((gt >= 0).sum(), 1)))
    return out + share


def run_collection(name, n_crop=None, k=None, auto=True, params=None):
    dataset, src, names, seed_fn, key, default_crop = COLLECTIONS[name]
    n_crop = default_crop if n_crop is None else n_crop
    source = load_tosca(DATA, src, dataset)
    q, sel = crop(source, seed_fn(source)[key], n_crop, name=f"{src}_{key}")
    targets = [load_tosca(DATA, n, dataset) for n in names]
    k = (12 if name == "speed60k" else 2 * len(names)) if k is None else k  # speed60k: Tam et al. 2014's K = 12
    t0 = time.perf_counter()
    params = params or {}
    find_parts(q, [targets[0]], 1, params)  # warm-up: numba compilation / caches, reported separately
    warmup = time.perf_counter() - t0
    runs = {}
    for label, kk in (("k", k), ("auto", None)) if (name != "speed60k" and auto) else (("k", k),):
        t0, c0 = time.perf_counter(), time.process_time()
        res = find_parts(q, targets, kk, params)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        parts = []
        for i in range(res.k):
            same, mirrored, same_share, mirrored_share = true_positive_rates(
                res, i, names, src, sel, targets, source.n_vertices, dataset
            )
            parts.append(
                {
                    "rank": i + 1,
                    "mesh": names[int(res.target_index[i])],
                    "matched": int(res.sizes[i]),
                    "coverage": round(int(res.sizes[i]) / q.n_vertices, 4),
                    "tp_same_limb": round(same, 4),
                    "tp_mirrored_limb": round(mirrored, 4),
                    "tp_share_same_limb": round(same_share, 4),
                    "tp_share_mirrored_limb": round(mirrored_share, 4),
                    "score": float(res.scores[i]),
                    "mean_confidence": float(res.confidence[i][res.maps[i] >= 0].mean()),
                }
            )
        n = len(names)
        first = parts[:n]
        runs[label] = {
            "k_requested": kk,
            "k_found": res.k,
            "wall_s": round(wall, 3),
            "process_cpu_s": round(cpu, 3),
            "timings_s": {a: round(b, 3) for a, b in res.timings.items()},
            "parts": parts,
            "first_n_same_limb_on_distinct_meshes": len({p["mesh"] for p in first if p["tp_same_limb"] >= 0.5}),
            "first_n_min_tp": min((p["tp_same_limb"] for p in first), default=0.0),
            # the share of the whole query mapped correctly (unmatched vertices count as misses)
            "first_n_min_tp_share": min((p["tp_share_same_limb"] for p in first), default=0.0),
            "first_n_mean_tp_share": round(
                float(np.mean([p["tp_share_same_limb"] for p in first])) if first else 0.0, 4
            ),
            "next_n_mirrored": sum(p["tp_mirrored_limb"] >= 0.5 for p in parts[n : 2 * n]),
            # the acceptance: first n parts = the query's limb on n distinct meshes, TP >= 94 % each
            "first_n_distinct_meshes_tp_ge_0.94": len({p["mesh"] for p in first if p["tp_same_limb"] >= 0.94}),
            "next_n_mirrored_distinct_meshes_tp_ge_0.5": len(
                {p["mesh"] for p in parts[n : 2 * n] if p["tp_mirrored_limb"] >= 0.5}
            ),
            "first_n_mean_coverage": round(float(np.mean([p["coverage"] for p in first])) if first else 0.0, 4),
            "cluster_sizes_top30": res.cluster_sizes[:30].tolist(),
            "info": res.info,
        }
    runs["warmup_s"] = round(warmup, 3)
    return {
        "query": {
            "dataset": dataset,
            "source": src,
            "vertices": q.n_vertices,
            "crop": f"{key}: the {n_crop} vertices nearest (edge-graph geodesic) to the tip (benchmarks/parts_data.py)",
        },
        "scene": {"meshes": names, "vertices": int(sum(t.n_vertices for t in targets))},
        "runs": runs,
    }


def machine():
    try:
        import numba

        numba_version = numba.__version__
    except ImportError:
        numba_version = None
    return {
        "platform": platform.platform(),
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "numba": numba_version,
        "load_average_1_5_15": [round(x, 2) for x in os.getloadavg()],
    }


def main(argv):
    which = argv[1] if len(argv) > 1 else "centaur"
    n_crop = int(argv[argv.index("--n-crop") + 1]) if "--n-crop" in argv else None
    out = Path(argv[argv.index("--out") + 1]) if "--out" in argv else OUT
    out.mkdir(parents=True, exist_ok=True)
    params = {}
    for i, a in enumerate(argv):
        if a == "--param":
            key, val = argv[i + 1].split("=", 1)
            params[key] = ast.literal_eval(val)
    for name in ["centaur", "horse", "faust"] if which == "all" else [which]:
        rec = {
            "benchmark": f"parts_{name}",
            "machine": machine(),
            "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "seed_reference": {"figure8_total_s": 86.0, "tp_mean": 0.9356, "hardware": "MATLAB, 4-core i7 3.2 GHz"},
            "command": ".venv/bin/python " + " ".join(["benchmarks/parts_figure8.py", *argv[1:]]),
            "budget_s": 30.0,
            **run_collection(name, n_crop, auto="--no-auto" not in argv, params=params),
        }
        rec["note"] = "timings exclude the warm-up call (numba compilation); the budget is 30 s on the 2-core machine"
        rec["ratio_total_over_budget"] = round(rec["runs"]["k"]["timings_s"]["total"] / 30.0, 3)
        suffix = f"_crop{n_crop}" if n_crop is not None else ""
        (out / f"parts_{name}{suffix}.json").write_text(json.dumps(rec, indent=1, default=float))
        r = rec["runs"]["k"]
        print(
            name,
            "total",
            r["timings_s"]["total"],
            "first-n distinct same-limb",
            r["first_n_same_limb_on_distinct_meshes"],
            "with tp>=0.94",
            r["first_n_distinct_meshes_tp_ge_0.94"],
            "min tp",
            r["first_n_min_tp"],
            "min/mean tp share",
            r["first_n_min_tp_share"],
            r["first_n_mean_tp_share"],
            "next-n mirrored",
            r["next_n_mirrored"],
            "auto k",
            rec["runs"].get("auto", {}).get("k_found"),
        )
        for p in r["parts"]:
            print("  ", p)


if __name__ == "__main__":
    main(sys.argv)

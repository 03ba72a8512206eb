"""Multi-part search on full-resolution TOSCA scenes (``tosca_hires_dev``) and on their 5k copies.

Usage::

    .venv/bin/python benchmarks/parts_hires.py [cat|dog|all] [--parts P1,P2,...] [--copies N]
        [--out DIR]

Scene: the first ``N`` poses of a class (default 6: cat0-cat5, 168k vertices; dog0-dog5,
152k), one call of :func:`nrp_core.parts.find_parts` with K = 2N. Queries: cut from pose 1
of the class with its landmarks (``landmarks/<class>.pid``, names in ``<class>.info``):

- a leg: the vertices within the edge-graph geodesic distance from the leg's tip landmark to
  its outer junction landmark (front/back, left/right);
- the head: within the distance from the mouth tip to the head-neck junction;
- the tail: its tip is the vertex farthest from the body's centre among those nearer the
  tail junction than every leg tip and the mouth; the tail is within the tip's distance to
  the junction.

The same vertex ids form the true part on every pose (identity ground truth within a
class). Each scene is run twice: at full resolution (the method's own proxies,
``resolution="auto"``) and with every mesh first brought to 5000 vertices
(:func:`nrp_core.mesh.decimate.decimated`, truth carried by nearest vertex). Per query and
scene:

- TPR per copy: the share of the query's vertices mapped within 0.05 sqrt(area of that
  copy) (edge-graph geodesic) of the truth, each copy taking its best part among the first N;
- coverage and leakage of each such part: the share of the true part's vertices labelled
  with it, and the share of its labelled vertices outside the true part;
- seconds of the call (wall), and their ratio to the 5k scene's in the same run.

Writes ``benchmarks/results/parts_hires[_<class>].json`` with the machine and versions.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from parts_figure8 import machine  # noqa: E402

from benchmarks.bench_pairwise import data_dir  # noqa: E402
from nrp_core.geodesics import edge_graph  # noqa: E402
from nrp_core.mesh import load_shape, make_shape  # noqa: E402
from nrp_core.mesh.decimate import decimated  # noqa: E402
from nrp_core.parts import find_parts  # noqa: E402

DATA = data_dir()
OUT = Path(__file__).resolve().parent / "results"
#: landmark rows (tip, junction) of each named part (see landmarks/<class>.info)
LIMBS = {"front_left": (5, 4), "back_left": (7, 6), "back_right": (9, 8), "front_right": (11, 10), "head": (0, 2)}
QUERIES = ("back_right", "back_left", "front_right", "front_left", "head", "tail")


def landmarks(cls: str) -> np.ndarray:
    return np.loadtxt(DATA / "tosca_hires_dev" / "landmarks" / f"{cls}.pid", dtype=np.int64)[:, 0]


def part_mask(shape, cls: str, part: str) -> np.ndarray:
    """``(n,) bool``: the named part of a pose (rule in the module doc)."""
    lm = landmarks(cls)
    g = edge_graph(shape)
    if part == "tail":
        d13 = dijkstra(g, indices=[lm[13]])[0]
        others = dijkstra(g, indices=lm[[0, 5, 7, 9, 11]]).min(axis=0)
        near = np.flatnonzero(d13 < others)
        d12 = dijkstra(g, indices=[lm[12]])[0]
        tip = int(near[np.argmax(d12[near])])
        radius = d13[tip]
    else:
        tip_row, junction_row = LIMBS[part]
        tip = int(lm[tip_row])
        radius = dijkstra(g, indices=[tip])[0][lm[junction_row]]
    return dijkstra(g, indices=[tip], limit=radius * 1.0001)[0] <= radius


def crop(shape, mask: np.ndarray, name: str):
    """``(query Shape, sel (q,) int64)``: the faces among ``mask``; query vertex i is ``sel[i]``."""
    sel = np.flatnonzero(mask)
    remap = np.full(shape.n_vertices, -1)
    remap[sel] = np.arange(sel.size)
    faces = shape.faces[mask[shape.faces].all(axis=1)]
    return make_shape(shape.vertices[sel], remap[faces], name=name), sel


def judge(res, copies, truth_of, true_masks, n_first):
    """Per copy: best TPR among the first ``n_first`` parts, and that part's coverage/leakage."""
    rows = {}
    for i in range(min(n_first, res.k)):
        ti = int(res.target_index[i])
        if ti < 0:
            continue
        m, truth = res.maps[i], truth_of[ti]
        mesh = copies[ti]
        ok = (m >= 0) & (truth >= 0)
        tpr = 0.0
        if ok.any():
            u = np.unique(truth[ok])
            d = dijkstra(edge_graph(mesh), indices=u, limit=0.05 * mesh.sqrt_area)
            e = d[np.searchsorted(u, truth[ok]), m[ok]]
            tpr = float((e <= 0.05 * mesh.sqrt_area).sum() / (truth >= 0).sum())
        labels, _ = res.mesh_labels(ti)
        region = labels == i
        true = true_masks[ti]
        cov = float(region[true].mean())
        leak = float((~true[region]).mean()) if region.any() else 1.0
        if ti not in rows or tpr > rows[ti]["tpr"]:
            rows[ti] = {
                "copy": mesh.name,
                "part": i,
                "tpr": round(tpr, 4),
                "coverage": round(cov, 4),
                "leakage": round(leak, 4),
            }
    for ti, mesh in enumerate(copies):
        rows.setdefault(ti, {"copy": mesh.name, "part": None, "tpr": 0.0, "coverage": 0.0, "leakage": 1.0})
    return [rows[t] for t in range(len(copies))]


def run_query(cls, full, part, n_copies):
    src = full[1]
    mask = part_mask(src, cls, part)
    query, sel = crop(src, mask, f"{src.name}_{part}")
    k = 2 * n_copies
    out = {"query_vertices": query.n_vertices}
    small = [decimated(m, 5000, name=f"{m.name}@5k") for m in full]
    # 5k truth: 5k vertex -> nearest full vertex (identity across poses) -> nearest 5k vertex
    near_full = [cKDTree(m.vertices).query(s.vertices)[1] for m, s in zip(full, small)]
    near_small = [cKDTree(s.vertices).query(m.vertices)[1] for m, s in zip(full, small)]
    q5 = decimated(query, max(20, int(round(query.n_vertices * 5000 / src.n_vertices))), name=f"{query.name}@5k")
    q5_src = sel[cKDTree(query.vertices).query(q5.vertices)[1]]  # full source vertex of each 5k query vertex
    for label, copies, q, truth_of, masks in (
        ("5k", small, q5, [ns[q5_src] for ns in near_small], [mask[nf] for nf in near_full]),
        ("full", full, query, [sel for _ in full], [mask for _ in full]),
    ):
        t0 = time.perf_counter()
        res = find_parts(q, copies, k)
        wall = time.perf_counter() - t0
        rows = judge(res, copies, truth_of, masks, n_copies)
        out[label] = {
            "seconds": round(wall, 2),
            "scene_vertices": int(sum(c.n_vertices for c in copies)),
            "resolution": res.info.get("resolution", "searched at full resolution"),
            "copies": rows,
            "min_tpr": min(r["tpr"] for r in rows),
            "mean_tpr": round(float(np.mean([r["tpr"] for r in rows])), 4),
            "min_coverage": min(r["coverage"] for r in rows),
            "max_leakage": max(r["leakage"] for r in rows),
        }
        print(
            cls,
            part,
            label,
            f"{wall:.1f}s",
            "min/mean TPR",
            out[label]["min_tpr"],
            out[label]["mean_tpr"],
            "min cov",
            out[label]["min_coverage"],
            "max leak",
            out[label]["max_leakage"],
            flush=True,
        )
    out["seconds_full_over_5k"] = round(out["full"]["seconds"] / max(out["5k"]["seconds"], 1e-9), 3)
    out["vertices_full_over_5k"] = round(out["full"]["scene_vertices"] / out["5k"]["scene_vertices"], 3)
    return out


def summary(rec: dict) -> list[dict]:
    """One row per class and query: the figures the acceptance names, both resolutions."""
    rows = []
    for cls, c in rec["classes"].items():
        for part, r in c["queries"].items():
            rows.append(
                {
                    "query": f"{cls} {part}",
                    "query_vertices": r["query_vertices"],
                    "min_tpr_full": r["full"]["min_tpr"],
                    "mean_tpr_full": r["full"]["mean_tpr"],
                    "min_tpr_5k": r["5k"]["min_tpr"],
                    "mean_tpr_5k": r["5k"]["mean_tpr"],
                    "min_coverage_full": r["full"]["min_coverage"],
                    "max_leakage_full": r["full"]["max_leakage"],
                    "seconds_full": r["full"]["seconds"],
                    "seconds_5k": r["5k"]["seconds"],
                    "seconds_full_over_5k": r["seconds_full_over_5k"],
                    "vertices_full_over_5k": r["vertices_full_over_5k"],
                }
            )
    return rows


def main(argv):
    which = argv[1] if len(argv) > 1 and not argv[1].startswith("--") else "all"
    parts = argv[argv.index("--parts") + 1].split(",") if "--parts" in argv else list(QUERIES)
    n_copies = int(argv[argv.index("--copies") + 1]) if "--copies" in argv else 6
    out_dir = Path(argv[argv.index("--out") + 1]) if "--out" in argv else OUT
    out_dir.mkdir(parents=True, exist_ok=True)
    classes = ["cat", "dog"] if which == "all" else [which]
    rec = {
        "benchmark": "parts_hires",
        "machine": machine(),
        "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "command": ".venv/bin/python " + " ".join(["benchmarks/parts_hires.py", *argv[1:]]),
        "acceptance": "every copy's best part TPR >= 0.95 per query at full resolution and at 5k; coverage >= 0.9, leakage <= 0.1",
        "classes": {},
    }
    warm = load_shape(DATA / "tosca_hires_dev" / "meshes" / "cat1.ply", name="cat1")
    warm_query, _ = crop(warm, part_mask(warm, "cat", "back_right"), "warm-up")
    find_parts(decimated(warm_query, 300), decimated(warm, 2500), 1)  # numba compilation, not timed
    for cls in classes:
        full = [
            load_shape(DATA / "tosca_hires_dev" / "meshes" / f"{cls}{i}.ply", name=f"{cls}{i}") for i in range(n_copies)
        ]
        rec["classes"][cls] = {
            "copies": [m.name for m in full],
            "queries": {p: run_query(cls, full, p, n_copies) for p in parts},
        }
    rec["summary"] = summary(rec)
    name = "parts_hires" if which == "all" else f"parts_hires_{which}"
    (out_dir / f"{name}.json").write_text(json.dumps(rec, indent=1, default=float))


if __name__ == "__main__":
    main(sys.argv)

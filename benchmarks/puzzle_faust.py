"""Multi-piece puzzles from FAUST_r (deterministic builder) and their evaluation.

Puzzle q (seeded by ``--seed`` and q): person ``q % 10``, ``3 + q % 4`` poses of that person,
each cut by a random plane into one connected piece covering 30-70% of the body (so pieces
overlap in varying amounts, some not at all); odd q also get an unrelated extra piece (a
TOSCA animal cut in the same way). Dense ground truth between pieces: every vertex goes to its
nearest ``.vts``-listed vertex on its own shape, then through the template row to the other
shape; a vertex whose image is not on the other piece has no counterpart (-1).

Usage: ``.venv/bin/python benchmarks/puzzle_faust.py [--n 6] [--seed 0] [--write DIR]
[--subdivide L]``; writes ``benchmarks/results/puzzle_faust.json``. ``--subdivide L``: every
piece subdivided L times (midpoint, 4^L times the vertices on the same surface, the original
vertices first), so the puzzle is solved on proxies (``solve_puzzle``'s automatic resolution);
maps are read at the original vertices, images snapped to the target piece's original
vertices, against the same truth; writes ``puzzle_faust_subdivide<L>.json``. Metrics per ordered pair with a true overlap
of at least 5% of the source piece: mean geodesic error on the target piece x100 / sqrt(area
of the target piece) (and / sqrt(area of the full body)), overlap IoU on the source piece;
per puzzle: extra pieces flagged, cycle consistency (share of i -> j -> k -> i round trips
within 0.05 sqrt(area_i)), time. The same-run baseline is pairwise ``partial2partial``
(``--no-baseline`` skips it), evaluated on the same pairs.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import trimesh
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from puzzle_smal import DATA, OUT, agg, machine  # noqa: E402

from nrp_core.datasets import read_vts_rows  # noqa: E402
from nrp_core.evaluate import GeodesicRows, evaluate_map  # noqa: E402
from nrp_core.match import match_shapes  # noqa: E402
from nrp_core.mesh import make_shape  # noqa: E402
from nrp_core.puzzle import solve_puzzle  # noqa: E402


def _load(path):
    m = trimesh.load(path, process=False, maintain_order=True)
    return np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64)


def cut_piece(V, F, rng):
    """``(vertex ids (p,), faces (q, 3) in piece indices)``: the largest component of the faces
    below a random plane, the plane placed so the kept vertex share is uniform in [0.3, 0.7]."""
    d = rng.normal(size=3)
    d /= np.linalg.norm(d)
    frac = rng.uniform(0.3, 0.7)
    h = V @ d
    keep_v = h <= np.quantile(h, frac)
    fk = F[np.all(keep_v[F], axis=1)]
    import scipy.sparse as sp

    n = V.shape[0]
    A = sp.coo_matrix((np.ones(fk.size), (np.repeat(fk[:, 0], 3), fk.reshape(-1))), shape=(n, n))
    _, lab = connected_components(A + A.T, directed=False)
    used = np.unique(fk)
    big = np.bincount(lab[used]).argmax()
    fk = fk[lab[fk[:, 0]] == big]
    ids = np.unique(fk)
    remap = np.full(n, -1)
    remap[ids] = np.arange(ids.size)
    return ids, remap[fk]


def dense_template_rows(V, vts_rows):
    """Template row per vertex ``(n,) int64``: the row of the nearest ``.vts``-listed vertex."""
    listed = np.asarray(vts_rows)
    first = {}
    for r, v in enumerate(listed):
        first.setdefault(int(v), r)
    lv = np.array(sorted(first))
    rows = np.array([first[v] for v in lv])
    nn = cKDTree(V[lv]).query(V)[1]
    return rows[nn]


def build(n_puzzles: int, seed: int):
    """List of puzzles: dicts with ``shapes`` (pieces), ``trows`` (template row per piece vertex, -1
    for extra pieces), ``body_area`` and ``extra`` (indices)."""
    root = DATA / "faust_r_5k"
    out = []
    for q in range(n_puzzles):
        rng = np.random.default_rng([seed, q])
        person = q % 10
        poses = rng.choice(10, size=3 + q % 4, replace=False)
        shapes, trows, areas, names = [], [], [], []
        for pose in poses:
            name = f"tr_reg_{10 * person + int(pose):03d}"
            V, F = _load(root / "off" / f"{name}.off")
            tr = dense_template_rows(V, read_vts_rows(root / "corres" / f"{name}.vts"))
            ids, Fp = cut_piece(V, F, rng)
            shapes.append(make_shape(V[ids], Fp, name=f"{name}_piece"))
            trows.append(tr[ids])
            areas.append(float(trimesh.Trimesh(V, F, process=False).area))
            names.append(name)
        extra = []
        if q % 2 == 1:
            animal = ["cat0", "dog0", "horse0", "wolf0", "centaur0"][(q // 2) % 5]
            V, F = _load(DATA / "tosca_r_5k_iso" / "off" / f"{animal}.off")
            # TOSCA is in other units: scale the animal to the bodies' area, so that only its
            # shape (not its size) tells it apart
            V = V * np.sqrt(np.mean(areas) / float(trimesh.Trimesh(V, F, process=False).area))
            ids, Fp = cut_piece(V, F, rng)
            pos = int(rng.integers(0, len(shapes) + 1))
            shapes.insert(pos, make_shape(V[ids], Fp, name=f"{animal}_extra"))
            trows.insert(pos, np.full(ids.size, -1))
            areas.insert(pos, float(trimesh.Trimesh(V, F, process=False).area))
            names.insert(pos, animal)
            extra = [pos]
        out.append({"q": q, "shapes": shapes, "trows": trows, "body_area": areas, "extra": extra, "names": names})
    return out


def truth(trows, i, j):
    """Dense ground truth piece i -> piece j ``(n_i,) int64``, -1 where j has no counterpart."""
    ti, tj = trows[i], trows[j]
    g = np.full(ti.size, -1, dtype=np.int64)
    if (ti < 0).all() or (tj < 0).all():
        return g
    order = np.argsort(tj, kind="stable")
    srt = tj[order]
    pos = np.searchsorted(srt, ti)
    pos = np.clip(pos, 0, srt.size - 1)
    hit = (srt[pos] == ti) & (ti >= 0)
    g[hit] = order[pos[hit]]
    return g


def _at_original(m, source, fine_target, target):
    """A map between subdivided pieces read at the original vertices of both (a subdivided
    piece's first rows are the original's internal vertices): ``m`` with ``target``
    (n_source original,) snapped to ``target``'s vertices."""
    rows = source.original_to_internal  # a fine piece's row k is the original piece's internal vertex k
    ok = rows >= 0
    img = np.where(ok, m.target[np.maximum(rows, 0)], -1)
    near = cKDTree(target.vertices).query(fine_target.vertices[fine_target.original_to_internal[np.maximum(img, 0)]])[1]
    m.target = np.where(img >= 0, target.internal_to_original[near], -1)
    m.confidence = np.where(ok, m.confidence[np.maximum(rows, 0)], 0.0)
    return m


def _original_vertices(shape):
    """``(n_original, 3)`` positions in original indices (NaN for vertices the mesh repair dropped)."""
    Vo = np.full((shape.n_original, 3), np.nan)
    Vo[np.asarray(shape.internal_to_original)] = shape.vertices
    return Vo


def cycle_rate(shapes, pairs, tol=0.05):
    ok = tot = 0
    for (i, j), mij in pairs.items():
        for k in range(len(shapes)):
            if k in (i, j) or (j, k) not in pairs or (k, i) not in pairs:
                continue
            x = np.flatnonzero(mij.target >= 0)
            y = pairs[(j, k)].target[mij.target[x]]
            x, y = x[y >= 0], y[y >= 0]
            z = pairs[(k, i)].target[y]
            x, z = x[z >= 0], z[z >= 0]
            Vo = _original_vertices(shapes[i])
            d = np.linalg.norm(Vo[x] - Vo[z], axis=1) / shapes[i].sqrt_area
            ok += int(np.sum(d < tol))
            tot += int(np.sum(np.isfinite(d)))
    return ok / tot if tot else None


def pair_score(pred, gt, target, body_area, rows):
    r = evaluate_map(pred, gt, target, rows=rows)
    e = r["mean_error"]
    return {
        "mean_error_x100": 100 * e if np.isfinite(e) else None,
        "mean_error_body_x100": 100 * e * target.sqrt_area / np.sqrt(body_area) if np.isfinite(e) else None,
        "iou": r.get("overlap", {"iou": float("nan")})["iou"],
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=6)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--write", default=None, help="also write the pieces as PLY files and truth under DIR")
    ap.add_argument("--no-baseline", action="store_true")
    ap.add_argument(
        "--baseline-pairs", type=int, default=3, help="baseline on the first B evaluated pairs of each puzzle"
    )
    ap.add_argument("--subdivide", type=int, default=0, help="subdivide every piece L times (module doc)")
    a = ap.parse_args()
    puzzles = build(a.n, a.seed)
    if a.subdivide:
        from nrp_core.mesh.subdivide import subdivided

        for pz in puzzles:
            pz["fine"] = [
                make_shape(*subdivided(s.vertices, s.faces, a.subdivide), name=f"{s.name}_x{4**a.subdivide}")
                for s in pz["shapes"]
            ]
    results = []
    pair_rows, base_rows = [], []
    for pz in puzzles:
        shapes = pz["shapes"]
        if a.write:
            d = Path(a.write) / f"puzzle_{pz['q']}"
            d.mkdir(parents=True, exist_ok=True)
            for n, s in enumerate(shapes):
                trimesh.Trimesh(s.vertices, s.faces, process=False).export(d / f"{n}_{s.name}.ply")
        t0 = time.perf_counter()
        res = solve_puzzle(pz.get("fine", shapes))
        t_puz = time.perf_counter() - t0
        if a.subdivide:  # the fine maps read at the original vertices (the first of each fine piece)
            res.pairs = {
                key: _at_original(m, shapes[key[0]], pz["fine"][key[1]], shapes[key[1]]) for key, m in res.pairs.items()
            }
        rows_cache = {}
        prs = []
        t_base = 0.0
        for i in range(len(shapes)):
            for j in range(len(shapes)):
                if i == j or i in pz["extra"] or j in pz["extra"]:
                    continue
                g = truth(pz["trows"], i, j)
                if (g >= 0).mean() < 0.05:
                    continue
                rows = rows_cache.setdefault(j, GeodesicRows(shapes[j]))
                m = res.pairs.get((i, j))
                pred = m.target if m is not None else np.full(shapes[i].n_original, -1)
                sc = pair_score(pred, g, shapes[j], pz["body_area"][j], rows)
                sc.update({"pair": [i, j], "true_overlap": float((g >= 0).mean())})
                if not a.no_baseline and len(prs) < a.baseline_pairs:
                    tb = time.perf_counter()
                    b = match_shapes(shapes[i], shapes[j], mode="partial2partial")
                    t_base += time.perf_counter() - tb
                    sc["baseline"] = pair_score(b.target, g, shapes[j], pz["body_area"][j], rows)
                    base_rows.append(sc["baseline"])
                prs.append(sc)
                pair_rows.append(sc)
        rec = {
            "q": pz["q"],
            "names": pz["names"],
            "n_vertices": [s.n_vertices for s in shapes],
            "extra_true": pz["extra"],
            "extra_found": res.extra,
            "extra_ok": sorted(res.extra) == sorted(pz["extra"]),
            "cycle_consistency": cycle_rate(shapes, res.pairs),
            "time_s": t_puz,
            "resolution": res.meta.get("resolution"),
            "baseline_pairs_time_s": t_base,
            "pairs": prs,
        }
        results.append(rec)
        print(json.dumps({k: v for k, v in rec.items() if k != "pairs"}), flush=True)
    cyc = [r["cycle_consistency"] for r in results if r["cycle_consistency"] is not None]
    out = {
        "benchmark": "puzzle_faust",
        "machine": machine(),
        "seed": a.seed,
        "n_puzzles": len(results),
        "puzzle": {k: agg(pair_rows, k) for k in ("mean_error_x100", "mean_error_body_x100", "iou")},
        "extra_flag_accuracy": float(np.mean([r["extra_ok"] for r in results])),
        "cycle_consistency_mean": float(np.mean(cyc)) if cyc else None,
        "time_s_median": float(np.median([r["time_s"] for r in results])),
        "subdivide": a.subdivide,
        "resolution": [r["resolution"] for r in results],
        "targets": {"mean_error_x100": "<= 6", "iou": ">= 0.8", "cycle": ">= 0.95", "extra": "all flagged"},
        "puzzles": results,
    }
    if base_rows:
        with_b = [r for r in pair_rows if "baseline" in r]
        out["puzzle_on_baseline_pairs"] = {
            k: agg(with_b, k) for k in ("mean_error_x100", "mean_error_body_x100", "iou")
        }
        out["baseline_partial2partial"] = {
            k: agg(base_rows, k) for k in ("mean_error_x100", "mean_error_body_x100", "iou")
        }
        out["baseline_s_per_pair_median"] = float(
            np.median([r["baseline_pairs_time_s"] / max(1, sum("baseline" in p for p in r["pairs"])) for r in results])
        )
    OUT.mkdir(exist_ok=True)
    name = f"puzzle_faust_subdivide{a.subdivide}.json" if a.subdivide else "puzzle_faust.json"
    (OUT / name).write_text(json.dumps(out, indent=1))
    print(json.dumps({k: v for k, v in out.items() if k != "puzzles"}, indent=1))


if __name__ == "__main__":
    main()

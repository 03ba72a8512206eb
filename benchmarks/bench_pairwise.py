"""Pairwise benchmark: nrp vs the baselines (nearest point, rigid ICP) and pyFM, same run.

    .venv/bin/python benchmarks/bench_pairwise.py --set faust --every 15
    .venv/bin/python benchmarks/bench_pairwise.py --set all
    .venv/bin/python benchmarks/bench_pairwise.py --set faust --pyfm-every 15 --tag _all   # all 300, pyFM on 20

Writes ``benchmarks/results/pairwise_<set>.json``: machine, package versions, per-pair
errors (mean geodesic error / sqrt(target area), x100), symmetric-aware errors where a
``.sym.vts`` exists, overlap IoU for partial sets, per-method means, medians of the
end-to-end times (load + eigenbases + descriptors + map + refinement), and the ratios
nrp / baseline. pyFM (``pyfmaps``, benchmark-only) runs on full sets with its documented
WKS + orientation + ZoomOut pipeline (field-notes 1.2). Data is read from the shared
folder by path (``$NRP_DATA_DIR`` or ../shared/data), never copied.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from nrp_core import baselines, datasets  # noqa: E402
from nrp_core.evaluate import GeodesicRows, evaluate_map  # noqa: E402
from nrp_core.match import match_shapes  # noqa: E402
from nrp_core.mesh import load_shape  # noqa: E402

SETS = ["faust", "tosca", "pfarm", "smal", "shrec16", "catlion"]
MODE = {
    "faust": "full",
    "tosca": "full",
    "catlion": "full",
    "pfarm": "partial",
    "shrec16": "partial",
    "smal": "partial2partial",
}
TARGETS = {"faust": 2.0, "tosca": 4.0, "pfarm": 8.0, "smal": 12.0, "shrec16": 6.0, "catlion": None}
NOTES = {
    "shrec16": "this sample's cut (cuts-cat1) is cut from the null cat itself, same pose and place (test copy: same "
    "coordinates to 1e-4 sqrt(area); train copy: null shape rescaled, area x0.95), so the nearest-point "
    "baseline is near exact by construction and says nothing about non-rigid matching; real SHREC'16 "
    "cuts come from deformed poses. The evaluation itself (geodesic error on the null shape, every part "
    "vertex has a gt) is right."
}


def data_dir() -> Path:
    d = datasets.find_shared_data()
    if d is None:
        raise SystemExit("shared data not found: set NRP_DATA_DIR")
    return d


def pyfm_map(src_path: Path, tgt_path: Path) -> np.ndarray:
    """pyFM's documented pipeline; returns source -> target vertex indices (file order)."""
    from pyFM.functional import FunctionalMapping
    from pyFM.mesh import TriMesh

    m1 = TriMesh.load(str(tgt_path), area_normalize=True, center=True)  # mesh1 = target
    m2 = TriMesh.load(str(src_path), area_normalize=True, center=True)  # mesh2 = source
    fm = FunctionalMapping(m1, m2)
    fm.preprocess(n_descr=100, descr_type="WKS", subsample_step=5, k_process=200, verbose=False)
    fm.fit(K=(50, 50), w_descr=1e0, w_lap=1e-2, w_dcomm=1e-1, w_orient=1e-1, verbose=False)
    FM_zo = fm.zoomout_refine(nit=100, step=1, subsample=3000, verbose=False)
    return np.asarray(fm.get_p2p(FM=FM_zo), dtype=np.int64)  # p2p_21: source vertex -> target vertex


class MemoRows:
    """:class:`GeodesicRows` that keeps every computed row, so pairs sharing a target (pfarm,
    shrec16) solve each source vertex once (rows are identical; only evaluation gets faster)."""

    def __init__(self, shape):
        self._rows = GeodesicRows(shape)
        self._memo: dict[int, np.ndarray] = {}

    def rows(self, sources: np.ndarray) -> np.ndarray:
        sources = np.asarray(sources, dtype=np.int64).reshape(-1)
        missing = np.array([s for s in np.unique(sources) if int(s) not in self._memo], dtype=np.int64)
        if missing.size:
            for s, r in zip(missing, self._rows.rows(missing)):
                self._memo[int(s)] = r
        return np.stack([self._memo[int(s)] for s in sources]) if sources.size else np.zeros((0, 0), np.float32)


def versions() -> dict:
    out = {}
    for mod in ("numpy", "scipy", "igl", "trimesh", "pyFM"):
        try:
            m = __import__(mod)
            out[mod] = getattr(m, "__version__", "?")
        except Exception:
            out[mod] = None
    return out


def run_set(
    name: str, every: int, limit: int | None, with_pyfm: bool, with_baselines: bool, pyfm_every: int = 1
) -> dict:
    pairs = datasets.dataset_pairs(data_dir(), name)[::every]
    if limit:
        pairs = pairs[:limit]
    mode = MODE[name]
    rows_cache: dict[str, MemoRows] = {}
    per_pair = []
    for i, p in enumerate(pairs):
        t0 = time.perf_counter()
        s, t = load_shape(p.source), load_shape(p.target)
        m = match_shapes(s, t, mode)
        t_nrp = time.perf_counter() - t0
        gt = p.ground_truth(s.n_original)
        gs = p.symmetric_ground_truth(s.n_original)
        key = str(p.target)
        if key not in rows_cache:
            rows_cache.clear()
            rows_cache[key] = MemoRows(t)
        rows = rows_cache[key]
        region = m.extras.get("target_region") if m.extras else None
        res = evaluate_map(
            m.target,
            gt,
            t,
            gt_sym=gs,
            rows=rows,
            partial=mode != "full",
            pred_target_region=None if region is None else region.astype(bool),
        )
        row = {
            "pair": p.name,
            "n_source": s.n_original,
            "n_target": t.n_original,
            "time_nrp_s": t_nrp,
            "nrp": 100 * res["mean_error"],
            "nrp_auc": res["princeton_auc"],
            "nrp_matched_fraction": m.matched_fraction,
            "detected_mode": m.meta.get("mode"),
        }
        if isinstance(m.meta.get("quality"), dict):  # full maps: the map's own quality score and its factors
            row["nrp_quality"] = m.meta["quality"]
        if "chosen" in m.meta:  # partial: rigid placement or spectral map
            row["nrp_chosen"] = m.meta["chosen"]
        if "mean_error_symmetric" in res:
            row["nrp_sym"] = 100 * res["mean_error_symmetric"]
            row["nrp_flip_fraction"] = res["flip_fraction"]
        if "overlap" in res:
            row["nrp_overlap"] = res["overlap"]
        if "target_overlap" in res:
            row["nrp_target_overlap"] = res["target_overlap"]
        if with_baselines:
            for bname, fn in (("nearest", baselines.nearest_point_map), ("rigid_icp", baselines.rigid_icp_map)):
                tb = time.perf_counter()
                T = s.vertex_map_to_original(fn(s, t), t)
                row[f"time_{bname}_s"] = time.perf_counter() - tb
                row[bname] = 100 * evaluate_map(T, gt, t, rows=rows)["mean_error"]
        if with_pyfm and mode == "full" and i % max(pyfm_every, 1) == 0:
            tb = time.perf_counter()
            try:
                T = pyfm_map(p.source, p.target)
                row["time_pyfm_s"] = time.perf_counter() - tb
                row["pyfm"] = 100 * evaluate_map(T, gt, t, rows=rows)["mean_error"]
            except Exception as exc:  # record, never hide
                row["pyfm_error"] = f"{type(exc).__name__}: {exc}"
        per_pair.append(row)
        print(
            json.dumps(
                {k: (round(v, 3) if isinstance(v, float) else v) for k, v in row.items() if not isinstance(v, dict)}
            ),
            flush=True,
        )
    summary: dict = {
        "set": name,
        "mode": MODE[name],
        "n_pairs": len(per_pair),
        "every": every,
        "target_x100": TARGETS[name],
    }
    if name in NOTES:
        summary["note"] = NOTES[name]
    for meth in ("nrp", "nrp_sym", "nearest", "rigid_icp", "pyfm"):
        vals = np.array([r[meth] for r in per_pair if meth in r], dtype=float)
        if vals.size:  # NaN: the method matched none of the ground-truth points (counted apart)
            summary[f"mean_{meth}"] = float(np.nanmean(vals)) if np.isfinite(vals).any() else float("nan")
            summary[f"n_no_evaluable_match_{meth}"] = int(np.sum(~np.isfinite(vals)))
            summary[f"n_above_10_{meth}"] = int(np.sum(vals[np.isfinite(vals)] > 10))
    for meth in ("nrp", "nearest", "rigid_icp", "pyfm"):
        ts = [r[f"time_{meth}_s"] for r in per_pair if f"time_{meth}_s" in r]
        if ts:
            summary[f"median_time_{meth}_s"] = float(np.median(ts))
    for base in ("nearest", "rigid_icp", "pyfm"):
        if f"mean_{base}" in summary and summary[f"mean_{base}"] > 0:
            summary[f"ratio_error_nrp_over_{base}"] = summary["mean_nrp"] / summary[f"mean_{base}"]
    if "median_time_pyfm_s" in summary:
        summary["ratio_time_nrp_over_pyfm"] = summary["median_time_nrp_s"] / summary["median_time_pyfm_s"]
    if pyfm_every > 1 and "mean_pyfm" in summary:  # pyFM on a subset: nrp on the same pairs, for a like-for-like ratio
        sub = [r for r in per_pair if "pyfm" in r]
        summary["pyfm_every"] = pyfm_every
        summary["n_pairs_pyfm"] = len(sub)
        summary["mean_nrp_on_pyfm_pairs"] = float(np.mean([r["nrp"] for r in sub]))
        summary["ratio_error_nrp_over_pyfm"] = summary["mean_nrp_on_pyfm_pairs"] / summary["mean_pyfm"]
    ious = [r["nrp_overlap"]["iou"] for r in per_pair if "nrp_overlap" in r]
    if ious:
        summary["mean_overlap_iou"] = float(np.mean(ious))
    tious = [r["nrp_target_overlap"]["iou"] for r in per_pair if "nrp_target_overlap" in r]
    if tious:  # the overlap estimated on the target side (partial2partial: both sides count)
        summary["mean_target_overlap_iou"] = float(np.mean(tious))
    return {"summary": summary, "pairs": per_pair}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", default="faust", choices=SETS + ["all"])
    ap.add_argument("--every", type=int, default=1, help="take every N-th pair (quick checks: 15)")
    ap.add_argument("--limit", type=int, default=None)
    ap.add_argument("--no-pyfm", action="store_true")
    ap.add_argument("--no-baselines", action="store_true")
    ap.add_argument(
        "--pyfm-every",
        type=int,
        default=1,
        help="pyFM only on every N-th of the selected pairs (it takes ~20 s a pair)",
    )
    ap.add_argument("--tag", default="", help="write pairwise_<set><tag>.json (e.g. _all), keeping other runs' files")
    args = ap.parse_args()
    out_dir = REPO / "benchmarks" / "results"
    out_dir.mkdir(parents=True, exist_ok=True)
    for name in SETS if args.set == "all" else [args.set]:
        t0 = time.perf_counter()
        res = run_set(name, args.every, args.limit, not args.no_pyfm, not args.no_baselines, args.pyfm_every)
        res["machine"] = {
            "platform": platform.platform(),
            "python": platform.python_version(),
            "cpu_count": os.cpu_count(),
            "load_average_at_end": os.getloadavg(),
        }
        res["versions"] = versions()
        res["wall_s"] = time.perf_counter() - t0
        res["command"] = " ".join(sys.argv)
        path = out_dir / f"pairwise_{name}{args.tag}.json"
        tmp = path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(res, indent=1))
        tmp.replace(path)
        print(json.dumps(res["summary"]), flush=True)


if __name__ == "__main__":
    main()

"""Learned correspondence to a reference (issue #7) on FAUST_r 5k: accuracy, incomplete scans, speed.

Train on tr_reg_000-079 (or load a trained model), test on tr_reg_080-099, reference
tr_reg_000, ground truth through the template ``.vts`` rows. In the same run: rigid ICP
(every test shape) and the axiomatic ``match_shapes`` pipeline (every ``--axiomatic-every``-th
test shape, it is slow) onto the same reference, the Princeton curves of all three, the
deterministic incomplete scans of :func:`nrp_core.learn.incomplete.benchmark_schedule`, and
prediction timings (network + top-k after features, fused as ``nrp predict`` runs it, beside the
same-run unfused baseline ``forward_numpy`` + ``softmax_topk``; features from scratch; medians
over repeats). ``--partial-refine`` adds the incomplete scans refined by
:func:`nrp_core.learn.refine.partial_zoomout_refine` (~5-10 s per scan).

    .venv/bin/python benchmarks/learned_faust.py --model MODEL.npz            # evaluate a model (~6-10 min loaded)
    .venv/bin/python benchmarks/learned_faust.py --train --model MODEL.npz    # train first (--time-limit S)

The incomplete-scan model (fine-tuned from the full one with one cut/hole piece per training
shape, ~18 min on 1 thread after the base model's 39 min):

    nrp train --faust DATA --init models/learned_faust_diffusion.npz --incomplete-copies 1 \
        --lr 5e-4 --rows 800 --time-limit 1080 -o models/learned_faust_diffusion_incomplete.npz

Writes ``benchmarks/results/learned_faust.json`` (``--out``) and a Princeton PNG beside it.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from nrp_core.baselines import rigid_icp_map  # noqa: E402
from nrp_core.datasets import find_shared_data  # noqa: E402
from nrp_core.evaluate import GeodesicRows, geodesic_diameter, pointwise_geodesic_error, princeton_curve  # noqa: E402
from nrp_core.learn.data import FAUST_REFERENCE, FAUST_TEST, FAUST_TRAIN, faust_labelled, faust_root  # noqa: E402
from nrp_core.learn.features import FeatureSpec, shape_features  # noqa: E402
from nrp_core.learn.incomplete import benchmark_schedule, make_incomplete  # noqa: E402
from nrp_core.learn.model import LearnedModel, forward_numpy, forward_topk, softmax_topk  # noqa: E402
from nrp_core.learn.patches import PatchSpec, patch_operator  # noqa: E402
from nrp_core.learn.predict import predict_map  # noqa: E402
from nrp_core.mesh import load_shape  # noqa: E402


def data_dir() -> Path:
    d = find_shared_data("faust_r_5k")
    if d is None:
        raise SystemExit("FAUST_r not found: set NRP_DATA_DIR to the shared data folder")
    return d


def versions() -> dict:
    import scipy

    out = {"python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__}
    try:
        import torch

        out["torch"] = torch.__version__
    except ImportError:
        out["torch"] = None
    return out


def summary(err_area: np.ndarray, sqrt_area: float, diam: float) -> dict:
    e_d = err_area * sqrt_area / diam
    radii, frac, auc = princeton_curve(err_area)
    return {
        "n_evaluated": int(err_area.size),
        "mean_error_x100_sqrt_area": float(100 * err_area.mean()),
        "median_error_x100_sqrt_area": float(100 * np.median(err_area)),
        "fraction_within_5pct_diameter": float(np.mean(e_d <= 0.05)),
        "fraction_within_2.5pct_diameter": float(np.mean(e_d <= 0.025)),
        "princeton_auc": auc,
        "princeton": {"radii": radii.round(4).tolist(), "fraction": frac.round(5).tolist()},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default=str(Path.home() / ".cache" / "nrp" / "models" / "learned_faust_diffusion.npz"))
    ap.add_argument("--train", action="store_true", help="train first and save to --model")
    ap.add_argument("--arch", default="diffusion", choices=["diffusion", "gcnn"])
    ap.add_argument("--epochs", type=int, default=25)
    ap.add_argument("--time-limit", type=float, default=2400.0, help="training stops after the epoch passing this (s)")
    ap.add_argument("--incomplete-copies", type=int, default=2, help="cut/holed copies of every training shape")
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--lr-schedule", default="cosine", choices=["constant", "cosine"])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--rows", type=int, default=800, help="labelled vertices per shape and training step")
    ap.add_argument(
        "--axiomatic-every", type=int, default=5, help="axiomatic pipeline on every N-th test shape (0: none)"
    )
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-refine", action="store_true", help="skip the ZoomOut-refined rows")
    ap.add_argument("--partial-refine", action="store_true", help="also refine the incomplete scans (partial ZoomOut)")
    ap.add_argument("--limit", type=int, default=None, help="only the first N test shapes (smoke runs)")
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results" / "learned_faust.json"))
    args = ap.parse_args()
    t_run = time.perf_counter()
    D = data_dir()
    root = faust_root(D)
    ref = load_shape(root / "off" / f"{FAUST_REFERENCE}.off")
    out: dict = {
        "benchmark": "learned_faust",
        "machine": {
            "platform": platform.platform(),
            "cpu_count": os.cpu_count(),
            "load_average_start": os.getloadavg(),
        },
        "versions": versions(),
        "data": "faust_r_5k",
        "train": f"{FAUST_TRAIN[0]}-{FAUST_TRAIN[-1]}",
        "test": f"{FAUST_TEST[0]}-{FAUST_TEST[-1]}",
        "reference": FAUST_REFERENCE,
        "labels": "template .vts rows composed to the reference; "
        "uncovered vertices are ignored in the loss and in the evaluation",
    }
    if args.train:
        from nrp_core.learn.training import train_model

        model, rec = train_model(
            faust_labelled(D, FAUST_TRAIN),
            ref.n_original,
            FAUST_REFERENCE,
            arch=args.arch,
            epochs=args.epochs,
            threads=args.threads,
            time_limit_s=args.time_limit,
            n_rows=args.rows,
            lr=args.lr,
            lr_schedule=args.lr_schedule,
            incomplete_copies=args.incomplete_copies,
            log=lambda s: print(s, file=sys.stderr, flush=True),
        )
        Path(args.model).parent.mkdir(parents=True, exist_ok=True)
        model.save(args.model)
    model = LearnedModel.load(args.model)
    out["model"] = {
        "path": str(args.model),
        "arch": model.config.get("arch"),
        "layers": model.layers,
        "features": model.config["features"],
        "training": model.config.get("training"),
    }
    rows = GeodesicRows(ref)
    diam = geodesic_diameter(ref, rows)
    out["reference_geodesic_diameter_over_sqrt_area"] = diam / ref.sqrt_area
    tests = faust_labelled(D, FAUST_TEST)[: args.limit]
    # one block of reference distance rows, from every vertex a test label can name (~3.5k x 5k)
    src = np.unique(np.concatenate([it.labels[it.labels >= 0] for it in tests]))
    dist = (src, rows.rows(src).astype(np.float32))

    def geo_err(pred, gt):
        return pointwise_geodesic_error(pred, gt, ref, dist_rows=dist)

    errs = {"learned": [], "learned_zoomout": [], "rigid_icp": [], "learned_on_axiomatic_subset": [], "axiomatic": []}
    per_shape, times_icp, times_axi = [], [], []
    for j, it in enumerate(tests):
        s = load_shape(it.mesh, name=it.name)
        m = predict_map(model, s, refine_reference=None if args.no_refine else ref)
        net_map = m.target if args.no_refine else m.extras["map_network"]
        e, _ = geo_err(net_map, it.labels)
        errs["learned"].append(e)
        if not args.no_refine:
            ez, _ = geo_err(m.target, it.labels)
            errs["learned_zoomout"].append(ez)
        t0 = time.perf_counter()
        icp = s.vertex_map_to_original(rigid_icp_map(s, ref), ref)  # internal -> original indices
        times_icp.append(time.perf_counter() - t0)
        ei, _ = geo_err(icp, it.labels)
        errs["rigid_icp"].append(ei)
        row = {
            "shape": it.name,
            "learned_x100": float(100 * e.mean()),
            "learned_within_5pct": float(np.mean(e * ref.sqrt_area / diam <= 0.05)),
            "rigid_icp_x100": float(100 * ei.mean()),
            "mean_confidence": m.mean_confidence,
            "top5_hit_within_5pct": None,
            "refine_s": m.meta.get("time_refine_s"),
        }
        if not args.no_refine:
            row["learned_zoomout_x100"] = float(100 * ez.mean())
            row["learned_zoomout_within_5pct"] = float(np.mean(ez * ref.sqrt_area / diam <= 0.05))
        # top-5: is any candidate within 5% of the diameter?
        ok = it.labels >= 0
        cand = np.stack([geo_err(m.topk_index[:, c], it.labels)[0] for c in range(m.topk_index.shape[1])])
        row["top5_hit_within_5pct"] = float(np.mean(cand.min(axis=0) * ref.sqrt_area / diam <= 0.05))
        if args.axiomatic_every and j % args.axiomatic_every == 0:
            from nrp_core.match import match_shapes

            t0 = time.perf_counter()
            am = match_shapes(s, ref, "full")
            times_axi.append(time.perf_counter() - t0)
            ea, _ = geo_err(am.target, it.labels)
            errs["axiomatic"].append(ea)
            errs["learned_on_axiomatic_subset"].append(e)
            row["axiomatic_x100"] = float(100 * ea.mean())
        per_shape.append(row)
        print(json.dumps(row), file=sys.stderr, flush=True)
        del ok
    out["full"] = {k: summary(np.concatenate(v), ref.sqrt_area, diam) for k, v in errs.items() if v}
    out["full"]["axiomatic_shapes"] = [r["shape"] for r in per_shape if "axiomatic_x100" in r]
    out["full"]["top5_hit_within_5pct_diameter"] = float(np.mean([r["top5_hit_within_5pct"] for r in per_shape]))
    out["per_shape"] = per_shape
    # incomplete scans
    inc, inc_ref, inc_rows = [], [], []
    for it, (frac, kind, seed) in zip(tests, benchmark_schedule(len(tests))):
        s = load_shape(it.mesh, name=it.name)
        piece = make_incomplete(s, frac, kind, seed)
        m = predict_map(model, piece.shape, refine_reference=ref if args.partial_refine else None)
        e, _ = geo_err(m.extras["map_network"] if args.partial_refine else m.target, it.labels[piece.kept])
        inc.append(e)
        inc_rows.append(
            {
                "shape": it.name,
                "kind": kind,
                "fraction_requested": frac,
                "fraction_removed": piece.fraction_removed,
                "x100": float(100 * e.mean()),
                "within_5pct": float(np.mean(e * ref.sqrt_area / diam <= 0.05)),
            }
        )
        if args.partial_refine:
            er, _ = geo_err(m.target, it.labels[piece.kept])
            inc_ref.append(er)
            inc_rows[-1].update(
                {
                    "refined_x100": float(100 * er.mean()),
                    "refine": m.meta.get("refine"),
                    "refined_within_5pct": float(np.mean(er * ref.sqrt_area / diam <= 0.05)),
                    "refine_s": m.meta.get("time_refine_s"),
                }
            )
        print(json.dumps(inc_rows[-1]), file=sys.stderr, flush=True)
    out["incomplete"] = {
        **summary(np.concatenate(inc), ref.sqrt_area, diam),
        "per_shape": inc_rows,
        "fraction_removed_range": [
            min(r["fraction_removed"] for r in inc_rows),
            max(r["fraction_removed"] for r in inc_rows),
        ],
    }
    if inc_ref:
        out["incomplete_refined"] = summary(np.concatenate(inc_ref), ref.sqrt_area, diam)
    # speed on one 5k test shape: network after features, features from scratch, total
    s = load_shape(tests[0].mesh)
    spec = FeatureSpec.from_dict(model.config["features"])
    pspec = PatchSpec.from_dict(model.config["patches"]) if "patches" in model.config else None
    t_feat, t_net, t_soft, t_fused = [], [], [], []
    for _ in range(args.repeats):
        fresh = load_shape(tests[0].mesh)
        t0 = time.perf_counter()
        feats = shape_features(fresh, spec, cache=False)
        patch = patch_operator(fresh, pspec, cache=False) if pspec is not None else None  # GCNN: patch operators too
        t_feat.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        fused = forward_topk(model, feats, patch, 5)  # what predict runs
        t_fused.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        logits = forward_numpy(model, feats, patch)  # the unfused baseline
        t_net.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        unfused = softmax_topk(logits, 5)
        t_soft.append(time.perf_counter() - t0)
    out["fused_equals_unfused"] = {
        "topk_index_equal": bool(np.array_equal(fused[0], unfused[0])),
        "max_abs_prob_diff": float(np.abs(fused[1] - unfused[1]).max()),
    }
    # numpy (what predict runs) against torch's forward of the same weights, on this real shape
    try:
        from nrp_core.learn.train_torch import forward_torch, network_from_model

        lt = forward_torch(network_from_model(model), feats, patch)
        pn, pt = (np.exp(z - z.max(1, keepdims=True)) for z in (logits, lt))
        pn, pt = pn / pn.sum(1, keepdims=True), pt / pt.sum(1, keepdims=True)
        out["numpy_vs_torch"] = {
            "max_abs_prob_diff": float(np.abs(pn - pt).max()),
            "max_abs_logit_diff": float(np.abs(logits - lt).max()),
            "logit_range": float(np.abs(lt).max()),
            "argmax_agreement": float(np.mean(pn.argmax(1) == pt.argmax(1))),
        }
    except ImportError:
        out["numpy_vs_torch"] = "torch not installed"
    med = statistics.median
    out["speed"] = {
        "shape": tests[0].name,
        "n_vertices": s.n_vertices,
        "repeats": args.repeats,
        "predict_after_features_s": med(t_fused),
        "baseline_unfused_s": med(t_net) + med(t_soft),
        "ratio_unfused_over_fused": (med(t_net) + med(t_soft)) / med(t_fused),
        "unfused_network_s": med(t_net),
        "unfused_softmax_topk_s": med(t_soft),
        "features_s": med(t_feat),
        "total_with_features_s": med(t_feat) + med(t_fused),
        "baseline_rigid_icp_s": med(times_icp),
        "baseline_axiomatic_s": med(times_axi) if times_axi else None,
        "ratio_axiomatic_over_learned_total": (med(times_axi) / (med(t_feat) + med(t_fused))) if times_axi else None,
        "numpy_threads": "default (BLAS, all cores)",
    }
    out["targets"] = {}
    for k in ("learned", "learned_zoomout"):
        if k in out["full"]:
            out["targets"][f"{k}_within_5pct_diameter"] = [
                0.97,
                out["full"][k]["fraction_within_5pct_diameter"] >= 0.97,
            ]
            out["targets"][f"{k}_mean_x100"] = [2.5, out["full"][k]["mean_error_x100_sqrt_area"] <= 2.5]
    out["targets"]["incomplete_within_5pct_diameter"] = [
        0.90,
        out["incomplete"]["fraction_within_5pct_diameter"] >= 0.90,
    ]
    if "incomplete_refined" in out:
        out["targets"]["incomplete_refined_within_5pct_diameter"] = [
            0.90,
            out["incomplete_refined"]["fraction_within_5pct_diameter"] >= 0.90,
        ]
    out["targets"]["predict_after_features_s"] = [0.5, out["speed"]["predict_after_features_s"] <= 0.5]
    tr = model.config.get("training") or {}
    if tr:  # wall time of training, features of the training shapes (and any base model's) included
        chain, total = tr, 0.0
        while chain:
            total += float(chain.get("train_time_s", 1e9)) + float(chain.get("features_time_s", 0.0))
            chain = chain.get("init") or {}
        out["training_wall_s_with_features"] = total
        out["targets"]["train_time_s"] = [2700, total <= 2700]
    out["machine"]["load_average_end"] = os.getloadavg()
    out["command"] = " ".join([Path(sys.executable).name, *sys.argv])
    out["benchmark_time_s"] = time.perf_counter() - t_run
    from nrp_core.fileio import atomic_write_text

    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out, json.dumps(out, indent=1))
    try:
        from nrp_core.evaluate.plot import plot_princeton

        curves = {
            f"learned ({model.config.get('arch')})": out["full"]["learned"],
            "rigid ICP": out["full"]["rigid_icp"],
        }
        if "learned_zoomout" in out["full"]:
            curves["learned + ZoomOut"] = out["full"]["learned_zoomout"]
        if "axiomatic" in out["full"]:
            curves["axiomatic (subset)"] = out["full"]["axiomatic"]
        curves["learned, incomplete scans"] = out["incomplete"]
        if "incomplete_refined" in out:
            curves["learned + partial ZoomOut, incomplete"] = out["incomplete_refined"]
        plot_princeton(curves, str(Path(args.out).with_suffix(".png")), "FAUST_r 5k onto tr_reg_000")
    except Exception as exc:  # plotting is optional
        print(f"no plot: {exc}", file=sys.stderr)
    print(json.dumps({k: out[k] for k in ("targets", "speed")}, indent=1))
    print(
        json.dumps(
            {
                k: {kk: vv for kk, vv in v.items() if kk != "princeton"}
                for k, v in out["full"].items()
                if isinstance(v, dict)
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()

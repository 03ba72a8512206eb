"""``nrp demo -o DIR``: the main job end to end on the bundled sample scene.

Matches two poses of the sample creature (full), a cut piece to a full pose (partial),
scores both against the ground truth that ships with the scene, carries colours
through the map with surface-point precision, and writes the numbers
(``DIR/summary.json``), the maps (``DIR/*.npz``) and pictures (``DIR/*.png``).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from nrp_core.errors import NRPInputError
from nrp_core.fileio import atomic_write_text

NAME = "demo"
HELP = "run the main job on the bundled sample scene and show the result"

JOBS = [
    # (label, source, target, mode, ground truth, symmetric ground truth)
    (
        "full: creature pose 0 -> pose 2",
        "creature/Creature_pose0.ply",
        "creature/Creature_pose2.ply",
        "full",
        "gt/Creature_pose0__Creature_pose2.npz",
        "gt/Creature_pose0__Creature_pose2.sym.npz",
    ),
    (
        "partial: cut piece of pose 1 -> full pose 1",
        "creature/Creature_pose1_partial_cut.ply",
        "creature/Creature_pose1.ply",
        "partial",
        "gt/Creature_pose1_partial_cut__Creature_pose1.npz",
        None,
    ),
]


def sample_data_dir() -> Path:
    """The committed sample scene folder (``sample_scenes/data``)."""
    import sample_scenes

    d = Path(sample_scenes.__file__).resolve().parent / "data"
    if not (d / "scenes.json").is_file():
        raise NRPInputError(
            f"the bundled sample scene is missing ({d}). Fix: reinstall nrp, or run 'nrp make-samples -o DIR'."
        )
    return d


def add_arguments(parser) -> None:
    parser.add_argument("-o", "--output", default="demo_out", metavar="DIR", help="output folder (default demo_out)")
    parser.add_argument("--no-pictures", action="store_true", help="skip the PNG pictures")


def run(args, ctx) -> dict:
    from nrp_core.align import robust_alignment
    from nrp_core.cli_checks import check_output_path
    from nrp_core.evaluate import evaluate_map
    from nrp_core.maps import Map
    from nrp_core.match import match_shapes
    from nrp_core.mesh import load_shape
    from nrp_core.render import colors_through_map, correspondence_colors, plot_curves, render_meshes
    from nrp_core.transfer import transfer_field

    out = check_output_path(args.output, folder=True, example="demo_out")
    data = sample_data_dir()
    out.mkdir(parents=True, exist_ok=True)
    results = []
    curves = []
    for i, (label, src_rel, tgt_rel, mode, gt_rel, sym_rel) in enumerate(JOBS):
        ctx.progress(f"{label}: loading")
        source, target = load_shape(data / src_rel), load_shape(data / tgt_rel)
        t0 = time.perf_counter()
        m = match_shapes(
            source, target, mode=mode, progress=lambda f, msg, label=label: ctx.progress(f"{label}: {msg}")
        )
        seconds = time.perf_counter() - t0
        map_path = out / f"map_{i}.npz"
        m.source_name, m.target_name = str(data / src_rel), str(data / tgt_rel)
        m.save(map_path)
        gt = Map.load(data / gt_rel).target
        gt_sym = Map.load(data / sym_rel).target if sym_rel else None
        metrics = evaluate_map(m.target, gt, target, gt_sym=gt_sym, pred_target_region=m.extras.get("target_region"))
        row = {
            "job": label,
            "source": src_rel,
            "target": tgt_rel,
            "mode": m.meta.get("mode", mode),
            "seconds": round(seconds, 2),
            "mean_error_x100": round(100 * metrics["mean_error"], 2),
            "princeton_auc": round(metrics["princeton_auc"], 3),
            "matched_fraction": round(m.matched_fraction, 3),
            "mean_confidence": round(m.mean_confidence, 3),
            "map_file": str(map_path),
        }
        if "overlap" in metrics:
            row["overlap_iou"] = round(metrics["overlap"]["iou"], 3)
        if "mean_error_symmetric" in metrics:
            row["mean_error_symmetric_x100"] = round(100 * metrics["mean_error_symmetric"], 2)
        results.append(row)
        curves.append((np.array(metrics["princeton"]["radii"]), np.array(metrics["princeton"]["fraction"]), label))
        if not args.no_pictures:
            tgt_colors = correspondence_colors(target.vertices)
            tgt_orig = target.values_to_original(tgt_colors, fill=0.5)
            # colours carried from the target to the source through the map, at surface points
            carried = transfer_field(m, target, source, tgt_orig)
            carried = np.where(np.isfinite(carried), carried, 0.55)
            snapped = colors_through_map(tgt_orig, m.target)
            pic = out / f"match_{i}.png"
            # show the target in the source's frame (rigid fit through the map) so poses compare
            ok = m.target >= 0
            al = robust_alignment(
                target.values_to_original(target.vertices)[m.target[ok]],
                source.values_to_original(source.vertices)[ok],
                "rigid",
            )
            render_meshes(
                pic,
                [
                    (al.apply(target.vertices), target.faces, tgt_colors, f"target: {Path(tgt_rel).stem}"),
                    (
                        source.vertices,
                        source.faces,
                        carried[source.internal_to_original],
                        f"source ({row['mode']}): colours through nrp's map",
                    ),
                    (
                        source.vertices,
                        source.faces,
                        snapped[source.internal_to_original],
                        "same, nearest matched vertex",
                    ),
                ],
            )
            row["picture"] = str(pic)
    if not args.no_pictures:
        plot_curves(out / "princeton.png", curves)
    summary = {"scene": str(data), "results": results}
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2))
    if not ctx.json_output:
        print(f"{'job':48s} {'mode':>8s} {'err x100':>9s} {'AUC':>6s} {'matched':>8s} {'time s':>7s}")
        for r in results:
            print(
                f"{r['job']:48s} {r['mode']:>8s} {r['mean_error_x100']:9.2f} {r['princeton_auc']:6.3f} "
                f"{r['matched_fraction']:8.1%} {r['seconds']:7.2f}"
            )
        print(
            f"wrote {out / 'summary.json'}"
            + ("" if args.no_pictures else f", pictures {out}/match_*.png, {out}/princeton.png")
        )
    return summary

"""``nrp evaluate MAP GT TARGET [--source MESH] [--sym GT_SYM] [-o OUT.json] [--plot PNG]``.

GT: a map file (``.npz`` from :meth:`nrp_core.maps.Map.save`) or a dataset file: ``.map`` /
partial_smal ``.vts`` / ``lion2cat`` (0-based, -1 none) or a BCICP ``.vts`` pair given as
``A.vts:B.vts`` (1-based template rows). ``--sym`` takes a symmetric ground truth in the
same forms (BCICP: ``A.vts:B.sym.vts``).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from nrp_core.cli_checks import check_output_path, json_safe
from nrp_core.errors import NRPInputError

NAME = "evaluate"
HELP = "accuracy of a map against ground truth: geodesic error, Princeton curve, overlap IoU"


def add_arguments(parser) -> None:
    parser.add_argument("map", metavar="MAP", help="map file written by 'nrp match'")
    parser.add_argument("gt", metavar="GT", help="ground truth: map .npz, .map, .vts (0-based), or A.vts:B.vts (BCICP)")
    parser.add_argument("target", metavar="TARGET", help="the target mesh of the map")
    parser.add_argument("--sym", metavar="GT_SYM", default=None, help="symmetric ground truth (BCICP: A.vts:B.sym.vts)")
    parser.add_argument("--normalize", choices=["sqrt_area", "diameter"], default="sqrt_area")
    parser.add_argument("-o", "--output", metavar="OUT.json", default=None, help="write the metrics JSON here")
    parser.add_argument("--plot", metavar="PNG", default=None, help="plot the Princeton curve (needs matplotlib)")


def read_ground_truth(spec: str, n_source: int, target=None) -> np.ndarray:
    """Ground truth ``(n_source,) int64`` from any supported form (see module docstring); a map
    file's ``topk_index`` is checked against the ``target`` Shape when given."""
    from nrp_core import datasets
    from nrp_core.maps import Map

    if ":" in spec and not Path(spec).exists():
        a, b = spec.split(":", 1)
        return datasets.bcicp_ground_truth(a, b, n_source)
    if spec.endswith(".npz"):
        gm = Map.load(spec)
        if target is not None:
            _topk_fits(gm, spec, target)
        return gm.target
    try:
        return datasets.read_map_0based(spec)
    except NRPInputError:
        raise


def _topk_fits(m, path: str, target) -> None:
    """A map file's ``topk_index`` must point at vertices of ``target`` (a Shape), as in every other reader."""
    if m.topk_index is not None and m.topk_index.max(initial=-1) >= target.n_original:
        raise NRPInputError(
            f"'{path}': 'topk_index' points to vertex {int(m.topk_index.max())} but '{target.name}' has "
            f"{target.n_original}. Fix: the map belongs to another mesh (or its direction is reversed)."
        )


def run(args, ctx) -> dict:
    from nrp_core.evaluate import evaluate_map
    from nrp_core.maps import Map
    from nrp_core.mesh import load_shape

    if args.output is not None:  # an empty -o '' is a bad path, not "no output"
        check_output_path(args.output, (".json",), example="metrics.json")
    if args.plot is not None:
        check_output_path(args.plot, (".png",), option="--plot", example="curve.png")
    m = Map.load(args.map)
    if not (m.target >= 0).any():
        raise NRPInputError(
            f"the map '{args.map}' matches no vertex (every entry is -1): there is nothing to evaluate. "
            "Fix: evaluate a map that matches some vertices (check the 'nrp match' run that wrote it)."
        )
    tgt = load_shape(args.target)
    _topk_fits(m, args.map, tgt)
    gt = read_ground_truth(args.gt, m.n_source, tgt)
    if gt.shape[0] != m.n_source:
        raise NRPInputError(
            f"the ground truth has {gt.shape[0]} entries but the map {m.n_source}. "
            "Fix: pass the ground truth of the map's source mesh (BCICP: SOURCE.vts:TARGET.vts)."
        )
    if not (gt >= 0).any():
        raise NRPInputError(
            f"the ground truth '{args.gt}' has no vertex with a counterpart (every entry is -1 or NaN). "
            "Fix: pass a ground truth with 0-based target vertex ids."
        )
    sym = read_ground_truth(args.sym, m.n_source, tgt) if args.sym else None
    region = m.extras.get("target_region") if m.extras else None
    ctx.progress("geodesic distances on the target")
    res = evaluate_map(m.target, gt, tgt, gt_sym=sym, normalize=args.normalize, pred_target_region=region)
    if res["n_evaluated"] == 0:
        raise NRPInputError(
            "no source vertex is matched in both the map and the ground truth, so no error can be measured. "
            "Fix: check that the map and the ground truth belong to the same pair of meshes."
        )
    res["x100"] = {"mean_error": 100 * res["mean_error"]}
    if "mean_error_symmetric" in res:
        res["x100"]["mean_error_symmetric"] = 100 * res["mean_error_symmetric"]
    if args.plot:
        from nrp_core.evaluate.plot import plot_princeton

        plot_princeton({Path(args.map).stem: res}, args.plot)
    res, not_finite = json_safe(res)
    warnings = [f"not a finite number, reported as null: {', '.join(not_finite[:5])}"] if not_finite else []
    res["warnings"] = warnings
    text = json.dumps(res, allow_nan=False)
    if args.output:
        from nrp_core.fileio import atomic_path

        with atomic_path(args.output, suffix=".json") as tmp:
            Path(tmp).write_text(text)
    if not ctx.json_output:
        if args.output:
            err, auc = res["mean_error"], res["princeton_auc"]
            print(
                f"mean error x100 {'n/a' if err is None else f'{100 * err:.2f}'}, "
                f"Princeton AUC {'n/a' if auc is None else f'{auc:.3f}'} -> {args.output}"
            )
        else:
            print(text)
    sys.stdout.flush()
    return {
        "mean_error": res["mean_error"],
        "princeton_auc": res["princeton_auc"],
        "output": args.output,
        "warnings": warnings,
    }

"""``nrp predict MODEL SHAPE -o OUT.npz [-k K]``: a map SHAPE -> the model's reference, with top-k candidates."""

from __future__ import annotations

from nrp_core.cli_checks import check_output_path, positive_int

NAME = "predict"
HELP = "map a shape onto a trained model's reference (no torch needed); writes map, confidence, topk_index, topk_prob"


def add_arguments(parser) -> None:
    parser.add_argument("model", metavar="MODEL", help="model file written by 'nrp train'")
    parser.add_argument("shape", metavar="SHAPE", help="mesh file (OBJ, PLY, OFF, STL, glTF)")
    parser.add_argument("-o", "--output", required=True, metavar="OUT.npz", help="map file to write")
    parser.add_argument(
        "-k",
        type=positive_int(1, 1000, example=5),
        default=5,
        help="candidates per vertex in topk_index/topk_prob, 1-1000 (default 5)",
    )
    parser.add_argument(
        "--refine",
        metavar="REFERENCE",
        default=None,
        help="the model's reference mesh: refine the hard map by ZoomOut (complete shapes; "
        "FAUST_r: 3.6 -> 2.2 x100 mean error) or by part-to-whole ZoomOut (incomplete scans); "
        "top-k stays the network's",
    )
    parser.add_argument(
        "--refine-mode",
        choices=["auto", "full", "partial"],
        default="auto",
        help="with --refine: full or partial ZoomOut; auto picks partial for a shape with a long boundary",
    )


def run(args, ctx) -> dict:
    from nrp_core.learn.model import LearnedModel
    from nrp_core.learn.predict import predict_map
    from nrp_core.mesh import load_shape

    check_output_path(args.output, (".npz",), example="map.npz")
    model = LearnedModel.load(args.model)
    shape = load_shape(args.shape)
    ref = load_shape(args.refine) if args.refine else None
    m = predict_map(
        model, shape, k=args.k, source_name=str(args.shape), refine_reference=ref, refine_mode=args.refine_mode
    )
    m.save(args.output)
    if not ctx.json_output:
        print(
            f"{args.output}: {m.n_source} vertices onto '{m.target_name}', mean confidence {m.mean_confidence:.2f}, "
            f"network {m.meta['time_network_s']:.2f} s, total {m.meta['time_total_s']:.2f} s"
        )
    warnings = (
        []
        if m.matched_fraction > 0
        else [
            f"the map matches no vertex of '{shape.name}' (every entry is -1). "
            "Fix: check that the shape resembles the model's reference."
        ]
    )
    return {
        "output": str(args.output),
        "n_source": m.n_source,
        "mean_confidence": m.mean_confidence,
        "time_network_s": m.meta["time_network_s"],
        "time_total_s": m.meta["time_total_s"],
        "warnings": warnings,
    }

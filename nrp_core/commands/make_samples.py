"""``nrp make-samples -o DIR [--seed S] [--size small|full]``: the sample scenes we own.

Writes deformable creatures and hands in several poses (each meshed on its own), partial
pieces (cuts, holes, noise, overlapping scans, an unrelated extra piece), a multi-part
query, a puzzle set, and their ground truth as map files, indexed by ``DIR/scenes.json``.
The same seed gives byte-identical files. The generator lives in :mod:`sample_scenes`
(shipped with the package); ``--size small`` is what ``sample_scenes/data`` holds.
"""

from __future__ import annotations

from nrp_core.cli_checks import check_output_path, int_range
from nrp_core.errors import NRPInputError

NAME = "make-samples"
HELP = "generate the sample scenes (posed creatures, hands, partial pieces) with ground truth"


def add_arguments(parser) -> None:
    parser.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="DIR",
        help="output folder (created; existing sample files are replaced)",
    )
    parser.add_argument(
        "--seed", type=int_range(0, example=0), default=0, help="random seed (default 0, the committed set)"
    )
    parser.add_argument(
        "--size",
        choices=("small", "full"),
        default="small",
        help="small: ~2.4-3.3k vertices per full pose (the committed set); full: ~4x the vertices",
    )


def run(args, ctx) -> dict:
    try:
        from sample_scenes.generate import generate
    except ImportError as exc:  # pragma: no cover - broken install
        raise NRPInputError(
            f"the sample generator is not installed ({exc}). Fix: reinstall nrp with 'pip install -e .'."
        ) from None
    out = check_output_path(args.output, folder=True, example="samples")
    index = generate(out, seed=args.seed, size=args.size, progress=ctx.progress)
    n_mesh, n_gt = len(index["meshes"]), len(index["ground_truth"])
    if not ctx.json_output:
        print(f"wrote {n_mesh} meshes and {n_gt} ground-truth files to {out} (index: {out / 'scenes.json'})")
    return {
        "output": str(out),
        "meshes": n_mesh,
        "ground_truth": n_gt,
        "seed": args.seed,
        "size": args.size,
        "index": str(out / "scenes.json"),
    }

"""``nrp puzzle PIECE... -o DIR``: solve a template-free puzzle (docs/contracts.md).

Writes ``DIR/pairs/<i>__<j>.npz`` (map file piece i -> piece j, 0-based command-line
positions, for every ordered pair that overlaps), ``DIR/labels/<i>.npy`` (int64 global label
per vertex of piece i, -1 none), ``DIR/confidence/<i>.npy`` (float32) and ``DIR/summary.json``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from nrp_core.cli_checks import check_output_path, finite_float, json_safe
from nrp_core.errors import NRPInputError
from nrp_core.modes import MATCH_RESOLUTIONS

NAME = "puzzle"
HELP = "template-free puzzle: overlaps, maps and a common labelling of N partial pieces"


def add_arguments(parser) -> None:
    parser.add_argument("pieces", metavar="PIECE", nargs="+", help="two or more mesh files (OBJ, PLY, OFF, STL, glTF)")
    parser.add_argument("-o", "--output", required=True, metavar="DIR", help="output folder (created)")
    parser.add_argument(
        "--min-overlap",
        type=finite_float(0.0, 1.0, lo_open=True, hi_open=True, example=0.05),
        default=None,
        metavar="F",
        help="smallest overlap (area fraction, in (0, 1)) that counts as overlapping (default 0.05)",
    )
    parser.add_argument(
        "--resolution",
        default="auto",
        choices=list(MATCH_RESOLUTIONS),
        help="auto (default): when a piece has more than 20000 vertices, every piece is solved as a "
        "decimated proxy at one spacing and the result lifted to every vertex; proxy: always so; "
        "full: the pieces as they are",
    )


def run(args, ctx) -> dict:
    from nrp_core.fileio import atomic_path
    from nrp_core.mesh import load_shape
    from nrp_core.puzzle import solve_puzzle

    if len(args.pieces) < 2:
        raise NRPInputError(
            f"a puzzle needs at least 2 pieces, got {len(args.pieces)}. Fix: list two or more mesh files."
        )
    out = check_output_path(args.output, folder=True, example="puzzle_out")
    shapes = [load_shape(p) for p in args.pieces]
    params = {"resolution": args.resolution}
    if args.min_overlap is not None:
        params["min_overlap"] = args.min_overlap
    res = solve_puzzle(shapes, params, progress=lambda f, msg: ctx.progress(f"{100 * f:3.0f}% {msg}"))
    for sub in ("pairs", "labels", "confidence"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    for (i, j), m in res.pairs.items():
        m.save(out / "pairs" / f"{i}__{j}.npz")
    for i, (lab, conf) in enumerate(zip(res.labels, res.confidence)):
        for sub, arr in (("labels", lab.astype(np.int64)), ("confidence", conf.astype(np.float32))):
            with atomic_path(out / sub / f"{i}.npy", suffix=".npy") as tmp:
                np.save(tmp, arr)
    summary, not_finite = json_safe({**res.summary(), "pieces": [str(p) for p in args.pieces]})
    warnings = (
        [f"not a finite number, written as null in summary.json: {', '.join(not_finite[:5])}"] if not_finite else []
    )
    if not res.pairs:
        warnings.append(
            "no two pieces overlap: no pair maps were written. "
            "Fix: check the pieces come from one shape, or lower --min-overlap."
        )
    summary["warnings"] = warnings
    with atomic_path(out / "summary.json", suffix=".json") as tmp:
        Path(tmp).write_text(json.dumps(summary, indent=1, default=str, allow_nan=False))
    if not ctx.json_output:
        print(
            f"{out}: {len(shapes)} pieces, {len(res.pairs)} overlapping ordered pairs, extra pieces {res.extra}, "
            f"{res.n_labels} template labels, {res.meta['time_total_s']:.1f} s"
        )
        print(f"  {res.meta['resolution']}")
    return {
        "output": str(out),
        "pairs": len(res.pairs),
        "extra": res.extra,
        "n_labels": res.n_labels,
        "time_s": res.meta["time_total_s"],
        "resolution": res.meta["resolution"],
        "warnings": warnings,
    }

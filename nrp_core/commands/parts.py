"""``nrp parts QUERY TARGET... [-k K | --auto] -o OUT.npz``: find the parts of TARGET that match QUERY.

Output (docs/contracts.md): ``maps`` int64 (K, n_query) target ORIGINAL vertex per
query vertex or -1 (on target mesh ``target_index[k]`` when several targets are given),
``scores`` float64 (K,) best first, ``sizes`` int64 (K,), ``confidence`` float32
(K, n_query), ``target_index`` int64 (K,), ``cluster_sizes`` int64, ``labels`` and
``inverse`` int64 (N,) over every target vertex (the part whose whole region holds it and
its query vertex, -1 none; target m at ``target_offsets[m]:target_offsets[m+1]``),
``meta`` JSON.
"""

from __future__ import annotations

import json

import numpy as np

from nrp_core.cli_checks import check_output_path, finite_float, positive_int
from nrp_core.fileio import atomic_path
from nrp_core.mesh import load_shape

NAME = "parts"
HELP = "find the K parts of TARGET (one mesh or a scene of several) that match a QUERY part, with dense maps"


def add_arguments(parser) -> None:
    parser.add_argument("query", metavar="QUERY", help="mesh of the query part")
    parser.add_argument("target", metavar="TARGET", nargs="+", help="target mesh(es); several form one scene")
    g = parser.add_mutually_exclusive_group()
    g.add_argument("-k", type=positive_int(1, 100, example=4), default=None, help="number of parts to find, 1-100")
    g.add_argument(
        "--auto",
        action="store_true",
        help="choose K automatically (default without -k): for several target meshes, each mesh's best same-side part plus, when every such mesh also has one, its best mirror image; for one mesh, the jumps in cluster sizes",
    )
    parser.add_argument(
        "--c0",
        type=finite_float(0.0, 1.0, hi_open=True, example=0.7),
        default=0.7,
        help="consistency threshold in [0, 1) (default 0.7)",
    )
    parser.add_argument(
        "--delta",
        type=finite_float(0.0, 1.0, lo_open=True, example=0.25),
        default=0.25,
        help="disc radius / query diameter, in (0, 1] (default 0.25)",
    )
    parser.add_argument(
        "-r",
        type=finite_float(0.0, 10.0, lo_open=True, example=2),
        default=2.0,
        help="raw candidates per query vertex (per target mesh), percent of |Q|, in (0, 10] (Tam et al. 2014's range; default 2)",
    )
    parser.add_argument(
        "--h",
        type=positive_int(1, 100, example=10),
        default=10,
        help="proposals per vertex and round, 1-100 (default 10)",
    )
    parser.add_argument("-o", "--output", metavar="OUT.npz", required=True, help="output parts file")


def empty_part_warnings(maps: np.ndarray) -> list[str]:
    """Warnings for a parts result ``maps (K, n_query) int64`` with no part, or with parts
    whose map matches no query vertex (all -1)."""
    if maps.shape[0] == 0:
        return ["no part like the query was found. Fix: check the query is a part of the target, or lower --c0."]
    empty = np.flatnonzero((maps < 0).all(axis=1))
    if empty.size == 0:
        return []
    return [
        f"part(s) {empty.tolist()} of {maps.shape[0]} match no query vertex (every entry -1). "
        "Fix: check the query is a part of the target, or lower --c0."
    ]


def run(args, ctx) -> dict:
    from nrp_core.parts import find_parts

    check_output_path(args.output, (".npz",), example="parts.npz")
    query = load_shape(args.query)
    targets = [load_shape(t) for t in args.target]
    res = find_parts(
        query,
        targets if len(targets) > 1 else targets[0],
        None if args.auto else args.k,
        {"c0": args.c0, "delta": args.delta, "r": args.r, "h": args.h},
        progress=lambda f, m: ctx.progress(f"{f:4.0%} {m}"),
    )
    arrays = res.to_arrays()
    with atomic_path(args.output, suffix=".npz") as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
    summary = {
        "output": args.output,
        "k": res.k,
        "psi_auto": res.psi_auto,
        "sizes": res.sizes.tolist(),
        "scores": res.scores.tolist(),
        "target_index": res.target_index.tolist(),
        "region_sizes": [int((res.labels == i).sum()) for i in range(res.k)],
        "resolution": res.info.get("resolution", "searched at full resolution"),
        "timings_s": {k: round(v, 3) for k, v in res.timings.items()},
        "warnings": empty_part_warnings(res.maps),
    }
    if not ctx.json_output:
        print(f"wrote {args.output}: {res.k} parts, sizes {summary['sizes']}")
    return json.loads(json.dumps(summary))

"""``nrp match SOURCE TARGET -o OUT.npz [--mode full|partial|partial2partial|auto]``."""

from __future__ import annotations

from nrp_core.cli_checks import check_output_path, positive_int
from nrp_core.errors import NRPInputError
from nrp_core.modes import (
    MATCH_MODES,
    MATCH_RESOLUTIONS,
    MIN_PROXY_VERTICES,
    PARTIAL_PROXY_VERTICES,
    PROXY_ABOVE_VERTICES,
    PROXY_VERTICES,
)
from nrp_core.params import BASIS_SIZE_OPTION

NAME = "match"
HELP = "dense correspondence SOURCE -> TARGET, written as a map file"


def add_arguments(parser) -> None:
    parser.add_argument("source", metavar="SOURCE", help="mesh file (OBJ, PLY, OFF, STL, glTF)")
    parser.add_argument("target", metavar="TARGET", help="mesh file")
    parser.add_argument("-o", "--output", required=True, metavar="OUT.npz", help="map file to write")
    parser.add_argument(
        "--mode",
        default="auto",
        choices=list(MATCH_MODES),
        help="full: both complete; partial: SOURCE is a part of TARGET; partial2partial: both partial; "
        "auto (default): decided from the shapes",
    )
    parser.add_argument(
        "--k",
        type=positive_int(10, 1000, example=120),
        default=None,
        metavar="K",
        help="final spectral basis size, 10-1000 (default per mode)",
    )
    parser.add_argument(
        "--resolution",
        default="auto",
        choices=list(MATCH_RESOLUTIONS),
        help=f"auto (default): a pair with a mesh above {PROXY_ABOVE_VERTICES} vertices is matched on decimated proxies "
        "and the map lifted to every vertex; proxy: always so; full: the meshes as they are",
    )
    parser.add_argument(
        "--proxy-vertices",
        type=positive_int(MIN_PROXY_VERTICES, example=PROXY_VERTICES),
        default=None,
        metavar="N",
        help=f"vertices of each proxy when proxies are made (default {PROXY_VERTICES} in full mode, "
        f"{PARTIAL_PROXY_VERTICES} in the partial ones)",
    )


def run(args, ctx) -> dict:
    from nrp_core.fmaps.full.quality import low_quality_warning, quality_of
    from nrp_core.match import match_shapes
    from nrp_core.mesh import load_shape

    check_output_path(args.output, (".npz",), example="map.npz")
    src = load_shape(args.source)
    tgt = load_shape(args.target)
    opts = {}
    if args.k is not None:
        smallest = min((src, tgt), key=lambda s: s.n_vertices)
        if args.k >= smallest.n_vertices:
            raise NRPInputError(
                f"--k {args.k} asks for more eigenfunctions than '{smallest.name}' has vertices "
                f"({smallest.n_vertices}). Fix: pass --k below {smallest.n_vertices}, or drop --k."
            )
        opts[BASIS_SIZE_OPTION] = args.k  # every mode's parameters name the final basis size alike (nrp_core.params)
    m = match_shapes(
        src,
        tgt,
        args.mode,
        opts,
        resolution=args.resolution,
        proxy_vertices=args.proxy_vertices,
        progress=lambda f, msg: ctx.progress(f"{100 * f:3.0f}% {msg}"),
    )
    m.save(args.output)
    quality = quality_of(m.meta)
    if not ctx.json_output:
        q = "" if quality is None else f", quality {quality:.2f}"
        print(
            f"{args.output}: {m.n_source} source vertices, mode {m.meta['mode']}, matched {100 * m.matched_fraction:.1f}%, "
            f"mean confidence {m.mean_confidence:.2f}{q}, {m.meta['time_total_s']:.1f} s"
        )
        if m.meta.get("proxy_vertices"):
            print(f"  {m.meta['resolution']}")
    warnings = (
        []
        if m.matched_fraction > 0
        else [
            f"the map matches no vertex of '{src.name}' (every entry is -1). "
            "Fix: check that the shapes overlap, or try another --mode."
        ]
    )
    low = low_quality_warning(m.meta, src.name)
    if low:
        warnings.append(low)
    left_out = (m.meta.get("components") or {}).get("left_out") or []
    if left_out:
        warnings.append(
            f"{len(left_out)} small piece(s) of '{src.name}' ({sum(p['vertices'] for p in left_out)} vertices) "
            "have no partner piece on the target and map to -1 (the main body is matched)."
        )
    return {
        "output": str(args.output),
        "mode": m.meta["mode"],
        "matched_fraction": m.matched_fraction,
        "mean_confidence": m.mean_confidence,
        "quality": quality,
        "low_quality": bool(low),
        "time_s": m.meta["time_total_s"],
        "resolution": m.meta.get("resolution", "matched at full resolution"),
        "warnings": warnings,
    }

"""``nrp extension build -o DIR [--platform P ...]``: the installable Blender extension zips."""

from __future__ import annotations

NAME = "extension"
HELP = "build and validate the Blender extension zips (one per platform, wheels bundled)"


def add_arguments(parser) -> None:
    sub = parser.add_subparsers(dest="extension_command", metavar="ACTION", required=True)
    b = sub.add_parser(
        "build", help="download the wheels, build one zip per platform and validate each with Blender's tool"
    )
    from nrp_core.extension_build import PLATFORMS

    b.add_argument("-o", "--output", required=True, metavar="DIR", help="folder for the zips")
    b.add_argument(
        "--platform",
        action="append",
        choices=PLATFORMS,
        metavar="PLATFORM",
        help=f"build only this platform (repeatable; default: all of {', '.join(PLATFORMS)})",
    )
    b.add_argument(
        "--wheel-cache", metavar="DIR", help="where downloaded wheels are kept (default: <nrp cache>/extension-wheels)"
    )
    b.add_argument(
        "--blender-ext", metavar="PATH", help="Blender's blender_ext.py (default: found in the installed bpy module)"
    )
    v = sub.add_parser("validate", help="validate an extension folder or zip with Blender's tool")
    v.add_argument("path", metavar="PATH")
    v.add_argument("--blender-ext", metavar="PATH")


def run(args, ctx) -> dict:
    from nrp_core import extension_build as eb
    from nrp_core.cli_checks import check_output_path

    if args.extension_command == "validate":
        out = eb.validate(args.path, eb.find_blender_ext(args.blender_ext))
        if not ctx.json_output:
            print(out)
        return {"path": args.path, "valid": True}
    check_output_path(args.output, folder=True, example="dist")
    res = eb.build(
        args.output, args.platform, wheel_cache=args.wheel_cache, blender_ext=args.blender_ext, log=ctx.progress
    )
    if not ctx.json_output:
        for plat, z in res.zips.items():
            print(f"{z}  {res.sizes[plat] / 1e6:.1f} MB  ({', '.join(res.wheels[plat])})")
    return {
        "zips": {p: str(z) for p, z in res.zips.items()},
        "sizes": res.sizes,
        "wheels": res.wheels,
        "skipped": res.skipped,
        "seconds": round(res.seconds, 2),
    }

"""``nrp info MESH...``: validate meshes and print what nrp sees (and repaired)."""

from __future__ import annotations

import sys

from nrp_core.mesh import load_shape

NAME = "info"
HELP = "check meshes: size, area, components, repairs"


def add_arguments(parser) -> None:
    parser.add_argument("meshes", nargs="+", metavar="MESH", help="OBJ, PLY, OFF, STL, glTF/GLB files")


def run(args, ctx) -> dict:
    shapes = []
    for path in args.meshes:
        s = load_shape(path)
        info = s.summary()
        shapes.append(info)
        if not ctx.json_output:
            print(
                f"{path}: {info['vertices']} vertices, {info['faces']} faces, area {info['area']:.6g}, "
                f"{info['components']} component(s){'' if info['manifold'] else ', non-manifold'}"
            )
            for w in info["warnings"]:
                print(f"  repaired/noted: {w}")
        sys.stdout.flush()
    return {"shapes": shapes}

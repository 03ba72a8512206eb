"""Headless use: open a .blend, match objects by name, save the result (optionally render it).

From a checkout (its root, or anywhere after ``pip install -e .``), with the bpy module
(``pip install bpy==5.0.1 'numpy<2'``)::

    python -m nrp_addon.headless scene.blend --source A --target B -o out.blend [--mode auto] [--deform TOL]

With a Blender binary (the extension installed, or this checkout on ``sys.path``)::

    blender --background --python nrp_addon/headless.py -- scene.blend --source A --target B -o out.blend

or from Python: ``nrp_addon.headless.match_blend("scene.blend", ["A"], "B", "out.blend")``.
Several ``--source`` objects may be given; each is matched onto ``--target``. The
result is the same as the Match button: the nrp_* attributes on every object.
Exit status: 0 done, 2 bad input (one ``error:`` line naming the fix), 1 failure.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

if __package__ in (None, ""):  # run as a file: `blender -b --python nrp_addon/headless.py -- ...`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    __package__ = Path(__file__).resolve().parent.name  # "nrp_addon", or "nrp" inside an installed extension

import bpy  # noqa: E402

from nrp_core.errors import NRPInputError  # noqa: E402
from nrp_core.modes import MATCH_MODES  # noqa: E402


def ensure_registered() -> None:
    """Register the add-on from this package unless an installed copy already provides it."""
    if not hasattr(bpy.types, "NRP_OT_match"):
        import importlib

        importlib.import_module(__package__).register()


def _select(source_names, target_name):
    objs = bpy.context.scene.objects
    missing = [n for n in list(source_names) + [target_name] if objs.get(n) is None]
    if missing:
        have = ", ".join(sorted(o.name for o in objs if o.type == "MESH")) or "none"
        raise NRPInputError(
            f"no object named {', '.join(repr(m) for m in missing)} in the scene "
            f"(meshes there: {have}). Fix: pass the names shown in Blender's Outliner."
        )
    if bpy.context.object is not None and bpy.context.object.mode != "OBJECT":
        bpy.ops.object.mode_set(mode="OBJECT")
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    for n in list(source_names) + [target_name]:
        objs[n].select_set(True)
    bpy.context.view_layer.objects.active = objs[target_name]


def match_blend(
    blend: str | os.PathLike,
    sources: list[str],
    target: str,
    output: str | os.PathLike,
    mode: str = "auto",
    render: str | os.PathLike | None = None,
    deform: float | None = None,
) -> dict:
    """Open ``blend``, match each of ``sources`` onto ``target``, save to ``output``.

    Returns the status of the run (``scene.nrp``: seconds, matched fraction, mean
    confidence, message). Raises :class:`NRPInputError` for missing files/objects and
    ``RuntimeError`` with Blender's report for a refused or failed match.
    """
    blend = Path(blend)
    if not blend.is_file():
        raise NRPInputError(f"'{blend}' does not exist. Fix: pass the path of a saved .blend file.")
    bpy.ops.wm.open_mainfile(filepath=str(blend.resolve()))
    ensure_registered()
    _select(sources, target)
    bpy.ops.nrp.match(mode=mode)
    s = bpy.context.scene.nrp
    status = {
        "seconds": s.last_seconds,
        "matched_fraction": s.last_matched_fraction,
        "mean_confidence": s.last_mean_confidence,
        "quality": s.last_quality,
        "message": s.last_message,
        "notes": s.last_notes,
    }
    if deform is not None:  # Deformation Report on every source (nrp_displacement + heat map)
        objs = bpy.context.scene.objects
        for o in bpy.context.view_layer.objects:
            o.select_set(o.name in sources)
        bpy.context.view_layer.objects.active = objs[sources[0]]
        bpy.ops.nrp.deform(align="rigid", tolerance=float(deform))
        status["deformation"] = s.last_deform_summary
    out = Path(output).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.stem + ".part.blend")
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp), copy=True, compress=True)
    os.replace(tmp, out)  # atomic: a killed run never leaves a half-written .blend
    if render:
        render_png(render)
    return {"output": str(out), **status}


def render_png(path: str | os.PathLike, *, width: int = 640, height: int = 320, samples: int = 16) -> str:
    """Render the meshes that carry ``nrp_color`` with Cycles on the CPU into a PNG.

    Adds (or reuses) a camera framing them from the front, a sun and a grey world,
    and gives them the NRP colour material.
    """
    import numpy as np

    from .viewport import assign_material

    scene = bpy.context.scene
    obs = [o for o in scene.objects if o.type == "MESH" and "nrp_color" in o.data.attributes]
    if not obs:
        raise NRPInputError("nothing to render: no mesh carries nrp_color. Fix: run a match first.")
    for o in scene.objects:  # render only the result
        if o.type == "MESH" and o not in obs:
            o.hide_render = True
    assign_material(obs)
    corners = np.array([o.matrix_world @ v.co for o in obs for v in o.data.vertices], dtype=np.float64)
    lo, hi = corners.min(0), corners.max(0)
    center, ext = (lo + hi) / 2, (hi - lo)
    cam_data = bpy.data.cameras.new("NRP Camera")
    cam_data.type = "ORTHO"
    cam_data.ortho_scale = float(max(ext[0], ext[2] * width / height) * 1.1)
    cam = bpy.data.objects.new("NRP Camera", cam_data)
    scene.collection.objects.link(cam)
    cam.location = (center[0], lo[1] - 3 * max(ext), center[2])
    cam.rotation_euler = (np.pi / 2, 0, 0)
    scene.camera = cam
    sun = bpy.data.objects.new("NRP Sun", bpy.data.lights.new("NRP Sun", "SUN"))
    sun.data.energy = 3.0
    sun.rotation_euler = (0.9, 0.2, -0.5)
    scene.collection.objects.link(sun)
    world = scene.world or bpy.data.worlds.new("NRP World")
    scene.world = world
    world.color = (0.8, 0.8, 0.8)
    if world.node_tree is not None:
        bg = world.node_tree.nodes.get("Background")
        if bg is not None:
            bg.inputs["Color"].default_value = (0.9, 0.9, 0.9, 1.0)
            bg.inputs["Strength"].default_value = 0.8
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.use_denoising = False
    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGB"
    scene.render.image_settings.compression = 90
    for stamp in ("filename", "date", "time", "render_time", "hostname"):  # no machine's paths or clock in the PNG
        setattr(scene.render, f"use_stamp_{stamp}", False)
    scene.render.filepath = str(Path(path).resolve())
    bpy.ops.render.render(write_still=True)
    return scene.render.filepath


def main(argv: list[str] | None = None) -> int:
    if argv is None:
        argv = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else sys.argv[1:]
    p = argparse.ArgumentParser(prog="python -m nrp_addon.headless", description=__doc__.split("\n\n")[0])
    p.add_argument("blend", help="input .blend file")
    p.add_argument("--source", action="append", required=True, help="object to match (repeatable)")
    p.add_argument("--target", required=True, help="reference object every source is matched onto")
    p.add_argument("-o", "--output", required=True, help="output .blend file")
    p.add_argument("--mode", default="auto", choices=list(MATCH_MODES))
    p.add_argument("--render", metavar="PNG", help="also render the result (Cycles, CPU) into this PNG")
    p.add_argument(
        "--deform",
        metavar="TOL",
        type=float,
        default=None,
        help="also run the Deformation Report on each source (tolerance in scene units, 0 = no verdict)",
    )
    args = p.parse_args(argv)
    try:
        res = match_blend(args.blend, args.source, args.target, args.output, args.mode, args.render, args.deform)
    except NRPInputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:  # an operator report ({'ERROR'}) surfaces as RuntimeError
        print(f"error: {str(exc).strip()}", file=sys.stderr)
        return 2
    print(
        f"wrote {res['output']}: {res['message']}, {100 * res['matched_fraction']:.0f}% matched, "
        f"mean confidence {res['mean_confidence']:.2f}, {res['seconds']:.1f} s"
    )
    if "deformation" in res:
        print(f"deformation: {res['deformation']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

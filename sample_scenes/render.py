"""Render a picture of the sample scenes (Cycles on the CPU, through the bpy module).

Usage::

    .venv/bin/python sample_scenes/render.py [--data sample_scenes/data] [--out docs/images/sample_scene.png]

Top row: the creature's four poses, each meshed on its own, and the leg query; bottom
row: the hand's three poses and the finger query. Every mesh is coloured through its
ground-truth map to pose 0 (colour = pose 0's position), so equal colours are
corresponding points: the picture shows the ground truth, not a matcher's result.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
if str(HERE.parent) not in sys.path:
    sys.path.insert(0, str(HERE.parent))

from sample_scenes.files import read_ply  # noqa: E402
from sample_scenes.make_blend import mesh_object  # noqa: E402


def _colours(data: Path, rel: str, body: str, stem: str) -> np.ndarray:
    v0, _ = read_ply(data / f"{body.lower()}/{body}_pose0.ply")
    lo, hi = v0.min(0), v0.max(0)
    base = 0.15 + 0.8 * (v0 - lo) / (hi - lo)
    if stem == f"{body}_pose0":
        return base
    if "query" in stem:  # the query is a piece of pose 0: its map to pose 0 is its parent's
        gt = np.load(data / f"gt/parts/{stem}__{body}_pose1.npz")["maps"][0]
        gt1 = np.load(data / f"gt/{body}_pose1__{body}_pose0.npz")["map"]
        t = gt1[gt]
    else:
        t = np.load(data / f"gt/{stem}__{body}_pose0.npz")["map"]
    out = np.full((len(t), 3), 0.5)
    out[t >= 0] = base[t[t >= 0]]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="render the sample scenes")
    ap.add_argument("--data", type=Path, default=HERE / "data")
    ap.add_argument("--out", type=Path, default=HERE.parent / "docs" / "images" / "sample_scene.png")
    ap.add_argument("--samples", type=int, default=16)
    ap.add_argument("--width", type=int, default=800)
    args = ap.parse_args(argv)

    import bpy

    index = json.loads((args.data / "scenes.json").read_text())
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    rows = [
        ("Creature", [f"creature/Creature_pose{i}.ply" for i in range(4)] + ["creature/Creature_leg_query.ply"]),
        ("Hand", [f"hand/Hand_pose{i}.ply" for i in range(3)] + ["hand/Hand_finger_query.ply"]),
    ]
    mat = bpy.data.materials.new("nrp_gt_colour")
    mat.use_nodes = True
    nodes = mat.node_tree.nodes
    bsdf = nodes["Principled BSDF"]
    attr = nodes.new("ShaderNodeAttribute")
    attr.attribute_name = "nrp_color"
    mat.node_tree.links.new(attr.outputs["Color"], bsdf.inputs["Base Color"])
    bsdf.inputs["Roughness"].default_value = 0.6
    y = 0.0
    lo_all, hi_all = np.full(3, np.inf), np.full(3, -np.inf)
    for body, rels in rows:
        x = 0.0
        scale = 1.0 if body == "Creature" else 1.6
        for rel in rels:
            v, f = read_ply(args.data / rel)
            stem = Path(rel).stem
            obj = mesh_object(bpy, stem, v, f)
            col = obj.data.color_attributes.new("nrp_color", "FLOAT_COLOR", "POINT")
            rgba = np.ones((len(v), 4), np.float32)
            rgba[:, :3] = _colours(args.data, rel, body, stem) ** 2.2  # scene-linear
            col.data.foreach_set("color", rgba.ravel())
            obj.data.materials.append(mat)
            c = v.mean(0)
            # lay each mesh upright-ish: drop onto z = 0, centre in x/y
            obj.scale = (scale, scale, scale)
            obj.location = (x - scale * c[0], y - scale * c[1], -scale * v[:, 2].min())
            world = scale * v + np.array(obj.location)
            lo_all, hi_all = np.minimum(lo_all, world.min(0)), np.maximum(hi_all, world.max(0))
            ext = scale * float(np.ptp(v[:, 0]))
            x += max(ext, 0.5) + 0.25
            scene.collection.objects.link(obj)
        y -= 1.6
        assert index["meshes"][rels[0]]["body"] == body
    centre = (lo_all + hi_all) / 2
    floor = bpy.data.meshes.new("floor")
    fx, fy = hi_all[0] - lo_all[0] + 8, hi_all[1] - lo_all[1] + 8
    floor.from_pydata(
        [
            (centre[0] - fx, centre[1] - fy, 0),
            (centre[0] + fx, centre[1] - fy, 0),
            (centre[0] + fx, centre[1] + fy, 0),
            (centre[0] - fx, centre[1] + fy, 0),
        ],
        [],
        [(0, 1, 2, 3)],
    )
    fo = bpy.data.objects.new("floor", floor)
    scene.collection.objects.link(fo)
    cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    cam.data.type = "ORTHO"
    tilt = np.radians(55)
    cam.data.ortho_scale = 1.08 * max(
        hi_all[0] - lo_all[0], 2.0 * ((hi_all[1] - lo_all[1]) * np.cos(tilt) + hi_all[2] * np.sin(tilt))
    )
    cam.location = tuple(centre + 20.0 * np.array([0.0, -np.sin(tilt), np.cos(tilt)]))
    cam.rotation_euler = (float(tilt), 0.0, 0.0)
    scene.collection.objects.link(cam)
    scene.camera = cam
    sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
    sun.data.energy = 3.0
    sun.rotation_euler = (np.radians(40), np.radians(20), np.radians(-30))
    scene.collection.objects.link(sun)
    world = bpy.data.worlds.new("world")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.8, 0.82, 0.86, 1.0)
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.6
    scene.world = world
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = args.samples
    scene.cycles.use_denoising = True  # OpenImageDenoise: smooth images also compress well
    scene.render.resolution_x = args.width
    scene.render.resolution_y = args.width // 2
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "RGB"
    scene.render.image_settings.compression = 90
    args.out.parent.mkdir(parents=True, exist_ok=True)
    scene.render.filepath = str(args.out)
    bpy.ops.render.render(write_still=True)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

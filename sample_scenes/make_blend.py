"""Build ``.blend`` scenes from the generated sample meshes, through the bpy module.

Usage::

    .venv/bin/python sample_scenes/make_blend.py [--data sample_scenes/data] [--out DIR]

Reads ``DATA/scenes.json`` and writes, into ``DIR`` (default ``DATA/blend``):

- ``creature.blend``: collections ``creature_full``, ``creature_partial``,
  ``creature_parts``; objects ``Creature_pose0`` ... ``Creature_pose1_partial_cut``,
  ``Creature_leg_query`` ...
- ``hand.blend``: collection ``hand`` (``Hand_pose0``, ``Hand_finger_query`` ...)
- ``puzzle.blend``: collection ``puzzle`` (``Puzzle_piece0`` ... ``Puzzle_piece4_extra``); ``creature.blend`` also holds ``Extra_blob``

Each object is named like its mesh file's stem, its mesh data holds the file's vertices
in the file's order (so vertex indices, and the ground-truth maps, are those of the
file), and objects are laid side by side with ``object.location`` only (mesh data is
untouched). Each object carries custom properties ``nrp_file`` (the mesh's path in
DATA) and ``nrp_what`` (its description). Each file opens with a selection ready for one
operator (``READY_FOR``; the scene's ``nrp_ready_for`` property says which). Files are
saved compressed.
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

BLEND_FILES = {
    "creature.blend": ["creature_full", "creature_partial", "creature_parts"],
    "hand.blend": ["hand"],
    "puzzle.blend": ["puzzle"],
}

#: What is selected (and active) when a file opens, ready for one add-on operator.
READY_FOR = {
    "creature.blend": (
        "Match (NRP > Match): Creature_pose1 onto the active Creature_pose0",
        ["Creature_pose1"],
        "Creature_pose0",
    ),
    "hand.blend": (
        "Find Parts (NRP > Find Parts): the active Hand_finger_query in Hand_pose1",
        ["Hand_pose1"],
        "Hand_finger_query",
    ),
    "puzzle.blend": (
        "Solve Puzzle (NRP > Solve Puzzle): all five pieces",
        ["Puzzle_piece0", "Puzzle_piece1", "Puzzle_piece2", "Puzzle_piece3", "Puzzle_piece4_extra"],
        "Puzzle_piece0",
    ),
}


def mesh_object(bpy, name: str, vertices: np.ndarray, faces: np.ndarray):
    """A new object ``name`` with a triangle mesh built by fast ``foreach_set``."""
    me = bpy.data.meshes.new(name)
    me.vertices.add(len(vertices))
    me.loops.add(faces.size)
    me.polygons.add(len(faces))
    me.vertices.foreach_set("co", np.ascontiguousarray(vertices, dtype=np.float32).ravel())
    me.loops.foreach_set("vertex_index", np.ascontiguousarray(faces, dtype=np.int32).ravel())
    me.polygons.foreach_set("loop_start", np.arange(0, faces.size, 3, dtype=np.int32))
    me.update(calc_edges=True)
    me.validate(verbose=False)
    me.polygons.foreach_set("use_smooth", np.ones(len(faces), dtype=bool))  # smooth shading
    return bpy.data.objects.new(name, me)


def build_blend(data: Path, out_path: Path, scenes: list[str], index: dict) -> dict[str, int]:
    """Write one ``.blend`` with a collection per scene; returns {object name: vertex count}."""
    import bpy

    bpy.ops.wm.read_homefile(use_empty=True)
    made: dict[str, object] = {}
    counts: dict[str, int] = {}
    for row, scene in enumerate(scenes):
        coll = bpy.data.collections.new(scene)
        bpy.context.scene.collection.children.link(coll)
        x = 0.0
        for rel in index["scenes"][scene]:
            info = index["meshes"][rel]
            name = info["object"]
            if name not in made:
                v, f = read_ply(data / rel)
                obj = mesh_object(bpy, name, v, f)
                obj["nrp_file"] = rel
                obj["nrp_what"] = info["what"]
                centre = v.mean(axis=0)
                extent = float((v.max(0) - v.min(0)).max())
                obj.location = (x - float(centre[0]), -2.5 * row - float(centre[1]), 0.0)
                x += extent + 0.3
                made[name] = obj
                counts[name] = len(v)
            coll.objects.link(made[name])
    ready = READY_FOR.get(out_path.name)
    if ready:
        what, selected, active = ready
        layer = bpy.context.view_layer
        for name in selected + [active]:
            if name in made:
                made[name].select_set(True, view_layer=layer)
        if active in made:
            layer.objects.active = made[active]
        bpy.context.scene["nrp_ready_for"] = what
    out_path.parent.mkdir(parents=True, exist_ok=True)
    bpy.context.preferences.filepaths.save_version = 0  # no .blend1 backups beside the files
    bpy.ops.wm.save_as_mainfile(filepath=str(out_path), compress=True)
    return counts


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--data", type=Path, default=HERE / "data", help="folder with scenes.json (default: sample_scenes/data)"
    )
    ap.add_argument("--out", type=Path, default=None, help="output folder (default: DATA/blend)")
    args = ap.parse_args(argv)
    index = json.loads((args.data / "scenes.json").read_text())
    out = args.out or args.data / "blend"
    for fname, scenes in BLEND_FILES.items():
        counts = build_blend(args.data, out / fname, scenes, index)
        print(f"{out / fname}: {len(counts)} objects ({', '.join(counts)})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

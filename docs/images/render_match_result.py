"""Render docs/images/match_result.png: the sample creature matched by the add-on.

    .venv/bin/python docs/images/render_match_result.py [OUT.png] [--partial]

Opens sample_scenes/data/blend/creature.blend, lines up another pose (left) and the
reference pose (right), matches the first onto the reference with bpy.ops.nrp.match
(mode full), and renders them straight away with Cycles on the CPU: no other step, the
colours are the ones Match writes (nrp_color: the reference's region palette, pulled
through the map; grey where a vertex has no partner), shown through the NRP material
as headless.render_png does. ``--partial`` adds the partial cut of the pose, matched in
partial mode.
"""

from __future__ import annotations

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

import bpy  # noqa: E402

from nrp_addon import headless  # noqa: E402

args = [a for a in sys.argv[1:] if not a.startswith("--")]
with_partial = "--partial" in sys.argv
out = Path(args[0]) if args else REPO / "docs" / "images" / "match_result.png"
bpy.ops.wm.open_mainfile(filepath=str(REPO / "sample_scenes" / "data" / "blend" / "creature.blend"))
headless.ensure_registered()
names = ["Creature_pose1", "Creature_pose0"] + (["Creature_pose1_partial_cut"] if with_partial else [])  # left to right
x = 0.0
for n in names:
    ob = bpy.data.objects[n]
    ob.location = (x, 0.0, 0.0)
    x += max(ob.dimensions[0], ob.dimensions[1]) + 0.4
bpy.context.view_layer.update()
ref = bpy.data.objects["Creature_pose0"]


def match(source: str, mode: str) -> None:
    for o in bpy.context.view_layer.objects:
        o.select_set(o.name in (source, ref.name))
    bpy.context.view_layer.objects.active = ref
    bpy.ops.nrp.match(mode=mode)
    s = bpy.context.scene.nrp
    print(
        f"{source} ({mode}): {100 * s.last_matched_fraction:.0f}% matched, "
        f"confidence {s.last_mean_confidence:.2f}, {s.last_seconds:.1f} s"
    )


match("Creature_pose1", "full")
if with_partial:
    match("Creature_pose1_partial_cut", "partial")


def face_like_reference(name: str) -> None:
    """For the picture only (after matching): turn a piece about z so that, through its
    match, it faces the same way as the reference."""
    import numpy as np

    ob = bpy.data.objects[name]
    n = len(ob.data.vertices)
    P = np.empty(n * 3, np.float32)
    ob.data.attributes["position"].data.foreach_get("vector", P)
    P = P.reshape(-1, 3)[:, :2].astype(float)
    m = np.empty(n, np.int32)
    ob.data.attributes["nrp_match"].data.foreach_get("value", m)
    R = np.empty(len(ref.data.vertices) * 3, np.float32)
    ref.data.attributes["position"].data.foreach_get("vector", R)
    R = R.reshape(-1, 3)[:, :2].astype(float)
    ok = m >= 0
    A, B = P[ok] - P[ok].mean(0), R[m[ok]] - R[m[ok]].mean(0)
    U, _, Vt = np.linalg.svd(B.T @ A)  # 2-D rotation taking A onto B (Kabsch)
    rot = U @ Vt
    if np.linalg.det(rot) < 0:
        U[:, -1] *= -1
        rot = U @ Vt
    ob.rotation_euler = (0.0, 0.0, float(np.arctan2(rot[1, 0], rot[0, 0])))


for n in names:
    if n != ref.name and "nrp_match" in bpy.data.objects[n].data.attributes:
        face_like_reference(n)
bpy.context.view_layer.update()
headless.render_png(out, width=640, height=280, samples=24)
print(f"wrote {out} ({out.stat().st_size / 1e3:.0f} KB)")

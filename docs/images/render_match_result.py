"""Render docs/images/match_result.png: the sample creature matched by the add-on.

    /work/venv/bin/python docs/images/render_match_result.py [OUT.png]

Opens sample_scenes/data/blend/creature.blend, lines up the reference pose, another
pose and a partial cut of it, matches both onto the reference with bpy.ops.nrp.match,
and renders them with Cycles on the CPU (nrp_color through the NRP material).
"""

from __future__ import annotations

import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

import bpy  # noqa: E402

from nrp_addon import headless  # noqa: E402

out = Path(sys.argv[1]) if len(sys.argv) > 1 else REPO / "docs" / "images" / "match_result.png"
bpy.ops.wm.open_mainfile(filepath=str(REPO / "sample_scenes" / "data" / "blend" / "creature.blend"))
headless.ensure_registered()
names = ["Creature_pose1", "Creature_pose0", "Creature_pose1_partial_cut"]  # left to right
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
    print(f"{source} ({mode}): {100 * s.last_matched_fraction:.0f}% matched, "
          f"confidence {s.last_mean_confidence:.2f}, {s.last_seconds:.1f} s")


match("Creature_pose1", "full")
try:
    match("Creature_pose1_partial_cut", "partial")
except RuntimeError as exc:  # the partial matcher may not be there yet
    print(f"partial match skipped: {exc}")
    bpy.data.objects["Creature_pose1_partial_cut"].hide_render = True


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
headless.render_png(out, width=720, height=300, samples=24)
print(f"wrote {out} ({out.stat().st_size / 1e3:.0f} KB)")

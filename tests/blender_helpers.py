"""Helpers for the add-on tests: scenes built from numpy arrays, mesh fingerprints.

Only imported by tests that already imported bpy (marked ``blender``).
"""

from __future__ import annotations

import hashlib

import bpy
import numpy as np

#: attribute data_type -> (foreach key, dtype, width), for fingerprints
_ATTR_LAYOUT = {
    "FLOAT": ("value", np.float32, 1), "INT": ("value", np.int32, 1), "BOOLEAN": ("value", bool, 1),
    "INT8": ("value", np.int8, 1), "FLOAT_VECTOR": ("vector", np.float32, 3), "FLOAT2": ("vector", np.float32, 2),
    "FLOAT_COLOR": ("color", np.float32, 4), "BYTE_COLOR": ("color", np.float32, 4),
    "INT32_2D": ("value", np.int32, 2), "QUATERNION": ("value", np.float32, 4), "FLOAT4X4": ("value", np.float32, 16),
}


def fresh_scene() -> None:
    """An empty scene (add-ons stay enabled, unlike read_factory_settings)."""
    bpy.ops.wm.read_homefile(use_empty=True)


def add_mesh(name: str, V: np.ndarray, F: np.ndarray, *, select: bool = True, active: bool = False):
    """Link a mesh object built from ``V (n, 3)`` and ``F (m, 3)`` (stored as float32/int32)."""
    me = bpy.data.meshes.new(name)
    me.vertices.add(len(V))
    me.loops.add(F.size)
    me.polygons.add(len(F))
    me.vertices.foreach_set("co", np.ascontiguousarray(V, dtype=np.float32).ravel())
    me.loops.foreach_set("vertex_index", np.ascontiguousarray(F, dtype=np.int32).ravel())
    me.polygons.foreach_set("loop_start", np.arange(0, F.size, 3, dtype=np.int32))
    me.update(calc_edges=True)
    me.validate(verbose=False)
    ob = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(ob)
    ob.select_set(select)
    if active:
        bpy.context.view_layer.objects.active = ob
    return ob


def select(objs, active=None) -> None:
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    for o in objs:
        o.select_set(True)
    bpy.context.view_layer.objects.active = active


def mesh_fingerprint(ob) -> str:
    """SHA-256 over every attribute (name, type, domain, bytes) of the mesh and the
    object's custom properties and active colour: equal iff nothing changed."""
    me = ob.data
    h = hashlib.sha256()
    for a in sorted(me.attributes, key=lambda a: a.name):
        h.update(f"{a.name}|{a.data_type}|{a.domain}|{len(a.data)}".encode())
        layout = _ATTR_LAYOUT.get(a.data_type)
        if layout and len(a.data):
            key, dtype, width = layout
            buf = np.empty(len(a.data) * width, dtype=dtype)
            a.data.foreach_get(key, buf)
            h.update(buf.tobytes())
    for k in sorted(ob.keys()):
        h.update(f"{k}={ob[k]!r}".encode())
    h.update(f"active={me.color_attributes.active_color_name}".encode())
    h.update(np.array(ob.matrix_world, dtype=np.float64).tobytes())
    return h.hexdigest()


def scene_fingerprint() -> dict[str, str]:
    return {o.name: mesh_fingerprint(o) for o in bpy.context.scene.objects if o.type == "MESH"}


def float32_exact(V: np.ndarray) -> np.ndarray:
    """``V`` rounded to float32, so the arrays a test keeps equal what Blender stores."""
    return np.asarray(V, dtype=np.float32).astype(np.float64)

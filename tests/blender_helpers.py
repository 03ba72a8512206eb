"""Helpers for the add-on tests: scenes built from numpy arrays, mesh fingerprints.

Only imported by tests that already imported bpy (marked ``blender``).
"""

from __future__ import annotations

import hashlib

import bpy
import numpy as np

#: attribute data_type -> (foreach key, dtype, width), for fingerprints
_ATTR_LAYOUT = {
    "FLOAT": ("value", np.float32, 1),
    "INT": ("value", np.int32, 1),
    "BOOLEAN": ("value", bool, 1),
    "INT8": ("value", np.int8, 1),
    "FLOAT_VECTOR": ("vector", np.float32, 3),
    "FLOAT2": ("vector", np.float32, 2),
    "FLOAT_COLOR": ("color", np.float32, 4),
    "BYTE_COLOR": ("color", np.float32, 4),
    "INT32_2D": ("value", np.int32, 2),
    "QUATERNION": ("value", np.float32, 4),
    "FLOAT4X4": ("value", np.float32, 16),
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


def planar_uv(ob):
    """Add a seamless UV map ``UVMap`` (u, v from x, y) per loop; returns it ``(n_loops, 2) float64``."""
    me = ob.data
    cv = np.empty(len(me.loops), np.int32)
    me.loops.foreach_get("vertex_index", cv)
    co = np.empty(len(me.vertices) * 3, np.float32)
    me.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    uv = 0.5 + 0.4 * co[cv, :2] / np.abs(co[:, :2]).max()
    me.uv_layers.new(name="UVMap").data.foreach_set("uv", uv.astype(np.float32).ravel())
    return uv.astype(np.float64)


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


# --------------------------------------------------------------------------
# Run in a subprocess by test_addon_extension.py (a fresh Blender process, with
# BLENDER_USER_RESOURCES pointing at a temporary folder set by the caller):
#     python tests/blender_helpers.py install-check ZIP REPO_DIR OUT_DIR
def _install_check(zip_path: str, repo_dir: str, out_dir: str) -> None:
    import importlib
    import json
    import os
    import sys
    from pathlib import Path

    import addon_utils

    out = Path(out_dir)
    info: dict = {"ops": {}}
    prefs = bpy.context.preferences
    prefs.extensions.repos.new(name="nrp_test", module="nrp_test", custom_directory=repo_dir)
    # Prefer the wheels the zip bundles over this venv's packages, as inside Blender
    # (where they are the only copies): their folder goes first on sys.path before the
    # install fills it (it must exist, or Python caches it as "no importer").
    site = (
        Path(bpy.utils.user_resource("EXTENSIONS"))
        / ".local"
        / "lib"
        / f"python{sys.version_info.major}.{sys.version_info.minor}"
        / "site-packages"
    )
    site.mkdir(parents=True, exist_ok=True)
    sys.path.insert(0, str(site))
    for extra in ("numba", "potpourri3d", "torch"):  # not in Blender, not bundled
        sys.modules[extra] = None
    importlib.invalidate_caches()
    info["preloaded"] = sorted(m for m in ("scipy", "igl", "trimesh", "nrp_core") if m in sys.modules)
    bpy.ops.extensions.package_install_files(filepath=zip_path, repo="nrp_test", enable_on_install=True)
    module = "bl_ext.nrp_test.nrp"
    info["check"] = list(addon_utils.check(module))
    import igl
    import scipy
    import trimesh

    import nrp_core

    info["scipy"] = scipy.__version__
    info["paths"] = {m.__name__: m.__file__ for m in (nrp_core, scipy, igl, trimesh)}
    info["site"] = str(site)
    info["registered"] = sorted(n for n in dir(bpy.ops.nrp))

    match_tasks = importlib.import_module(module + ".tasks.match")
    addon_prefs = bpy.context.preferences.addons[module].preferences
    prefs_mod = importlib.import_module(module + ".prefs")
    # empty folder preference: the extension's own user folder, with the size limit
    default = prefs_mod.cache_dir(bpy.context)
    info["default_cache"] = [default.directory, default.max_bytes]
    info["extension_user_cache"] = bpy.utils.extension_path_user(module, path="cache")
    addon_prefs.cache_dir = str(out / "cache")
    info["prefs_cache_dir"] = prefs_mod.cache_dir(bpy.context).directory
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from conftest import icosphere

    fresh_scene()
    V, F = icosphere(2)
    S = V * np.array([1.35, 1.0, 0.8])
    add_mesh("Source", S, F)
    add_mesh("Reference", V, F, active=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(out / "input.blend"))  # load the scene as a user would
    fresh_scene()
    bpy.ops.wm.open_mainfile(filepath=str(out / "input.blend"))
    select([bpy.data.objects["Source"], bpy.data.objects["Reference"]], bpy.data.objects["Reference"])
    # 1. the operator's steps with the core's Map kept, to compare exactly
    task = match_tasks.MatchTask(mode="full")
    data = task.read(bpy.context)
    result = task.compute(data, lambda f, m: None)
    task.apply(bpy.context, data, result)
    core = result["maps"]["Source"]
    src_me = bpy.data.objects["Source"].data
    written_m = np.empty(len(src_me.vertices), np.int32)
    written_c = np.empty(len(src_me.vertices), np.float32)
    src_me.attributes["nrp_match"].data.foreach_get("value", written_m)
    src_me.attributes["nrp_confidence"].data.foreach_get("value", written_c)
    np.savez(
        out / "core.npz",
        target=core.target,
        confidence=core.confidence,
        written_match=written_m,
        written_confidence=written_c,
    )
    # 2. every operator through bpy.ops, as a script would call them
    info["ops"]["match"] = sorted(bpy.ops.nrp.match(mode="full"))
    ref = bpy.data.objects["Reference"]
    w = ref.data.attributes.new("weight", "FLOAT", "POINT")
    w.data.foreach_set("value", np.linspace(0, 1, len(V), dtype=np.float32))
    select([bpy.data.objects["Source"], ref], ref)  # the active mesh is the transfer's source
    info["ops"]["transfer"] = sorted(bpy.ops.nrp.transfer(attribute="weight", precision="vertex"))
    sm = bpy.data.objects["Source"].data
    got_w, got_m = np.empty(len(sm.vertices), np.float32), np.empty(len(sm.vertices), np.int32)
    sm.attributes["weight"].data.foreach_get("value", got_w)
    sm.attributes["nrp_match"].data.foreach_get("value", got_m)
    want = np.where(got_m >= 0, np.linspace(0, 1, len(V), dtype=np.float32)[np.maximum(got_m, 0)], 0)
    info["transfer_exact"] = bool(np.array_equal(got_w, want))
    info["ops"]["show_colors"] = sorted(bpy.ops.nrp.show_colors())
    info["ops"]["color_material"] = sorted(bpy.ops.nrp.color_material())
    select([bpy.data.objects["Source"], ref], ref)
    if "find_parts" in info["registered"]:
        import time

        t0 = time.perf_counter()
        try:
            info["ops"]["find_parts"] = sorted(bpy.ops.nrp.find_parts(k=1))
            info["find_parts_seconds"] = time.perf_counter() - t0
        except RuntimeError as exc:
            info["ops"]["find_parts"] = [f"report: {exc}"]
    blend = out / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))

    def dump(tag):
        arrays = {}
        for ob in (bpy.data.objects["Source"], bpy.data.objects["Reference"]):
            for a in ob.data.attributes:
                if a.name.startswith("nrp_") or a.name == "weight":
                    key, dtype, width = _ATTR_LAYOUT[a.data_type]
                    buf = np.empty(len(a.data) * width, dtype)
                    a.data.foreach_get(key, buf)
                    arrays[f"{ob.name}/{a.name}/{a.data_type}/{a.domain}"] = buf
            arrays[f"{ob.name}/partner"] = np.array(str(ob.get("nrp_partner", "")))
            arrays[f"{ob.name}/active_color"] = np.array(str(ob.data.color_attributes.active_color_name))
        np.savez(out / f"{tag}.npz", **arrays)

    dump("saved")
    fresh_scene()
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    dump("reloaded")
    select([bpy.data.objects["Source"], bpy.data.objects["Reference"]], bpy.data.objects["Reference"])
    if "solve_puzzle" in info["registered"]:  # after the save/reload check: it rewrites partners
        try:
            info["ops"]["solve_puzzle"] = sorted(bpy.ops.nrp.solve_puzzle())
        except RuntimeError as exc:
            info["ops"]["solve_puzzle"] = [f"report: {exc}"]
    info["ops"]["clear"] = sorted(bpy.ops.nrp.clear())
    info["after_clear"] = sorted(
        a.name
        for o in (bpy.data.objects["Source"], bpy.data.objects["Reference"])
        for a in o.data.attributes
        if a.name.startswith("nrp_")
    )
    addon_utils.disable(module, default_set=True)
    info["disabled_ok"] = not hasattr(bpy.types, "NRP_OT_match")
    (out / "info.json").write_text(json.dumps(info, indent=1))
    os._exit(0)  # skip Blender's slow atexit teardown


if __name__ == "__main__":
    import sys

    if len(sys.argv) == 5 and sys.argv[1] == "install-check":
        _install_check(*sys.argv[2:5])
    else:
        raise SystemExit("usage: python tests/blender_helpers.py install-check ZIP REPO_DIR OUT_DIR")


def fail_on_second_write(monkeypatch, task_class) -> list:
    """Make ``task_class.write`` raise ``RuntimeError("disk full")`` on its second object;
    returns the list of object names it was called for."""
    real = task_class.write
    calls: list = []

    def failing(self, ob, *args):
        calls.append(ob.name)
        if len(calls) == 2:
            raise RuntimeError("disk full")
        return real(self, ob, *args)

    monkeypatch.setattr(task_class, "write", failing)
    return calls

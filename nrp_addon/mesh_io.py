"""Blender meshes <-> numpy arrays: the only module that reads or writes mesh data.

All bulk transfers use ``foreach_get`` / ``foreach_set`` with the exact dtypes Blender
stores (``float32`` for floats and colours, ``int32`` for ints; blender-notes §3.1):
a wrong dtype is either slow (int64 into INT) or an error (float64 into INT).

Results are written as the POINT attributes of docs/contracts.md:

=================  ===========  ======  =========================================
name               type         domain  meaning
=================  ===========  ======  =========================================
``nrp_color``      FLOAT_COLOR  POINT   matched vertices share a colour (linear RGBA)
``nrp_match``      INT          POINT   partner vertex index, -1 none
``nrp_confidence`` FLOAT        POINT   in [0, 1], 0 where ``nrp_match`` is -1
``nrp_part``       INT          POINT   part / cluster id, -1 none
=================  ===========  ======  =========================================

plus the object custom property ``nrp_partner`` (str, the partner object's name).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import bpy
import numpy as np

from nrp_core.errors import NRPInputError

#: name -> (data_type, domain, foreach key, numpy dtype, values per element)
NRP_ATTRIBUTES: dict[str, tuple[str, str, str, type, int]] = {
    "nrp_color": ("FLOAT_COLOR", "POINT", "color", np.float32, 4),
    "nrp_match": ("INT", "POINT", "value", np.int32, 1),
    "nrp_confidence": ("FLOAT", "POINT", "value", np.float32, 1),
    "nrp_part": ("INT", "POINT", "value", np.int32, 1),
}
#: Object custom properties the add-on writes.
NRP_OBJECT_PROPS = ("nrp_partner", "nrp_method")

#: Modifier types that only move vertices (evaluation keeps the vertex count/order).
_TOPOLOGY_KEEPING = {
    "ARMATURE",
    "CAST",
    "CURVE",
    "DISPLACE",
    "HOOK",
    "LAPLACIANDEFORM",
    "LATTICE",
    "MESH_DEFORM",
    "SHRINKWRAP",
    "SIMPLE_DEFORM",
    "SMOOTH",
    "CORRECTIVE_SMOOTH",
    "LAPLACIANSMOOTH",
    "SURFACE_DEFORM",
    "WARP",
    "WAVE",
    "DATA_TRANSFER",
    "VERTEX_WEIGHT_EDIT",
    "VERTEX_WEIGHT_MIX",
    "VERTEX_WEIGHT_PROXIMITY",
    "UV_PROJECT",
    "UV_WARP",
    "NORMAL_EDIT",
    "WEIGHTED_NORMAL",
    "MESH_CACHE",
    "MESH_SEQUENCE_CACHE",
}


def type_phrase(object_type: str) -> str:
    """'an Empty', 'a Curve', 'a Grease Pencil' from an Object.type enum value."""
    word = object_type.replace("_", " ").title()
    return f"{'an' if word[:1] in 'AEIOU' else 'a'} {word}"


@dataclass
class MeshArrays:
    """One object's geometry as nrp_core wants it.

    ``vertices`` ``(n, 3) float64`` in world space (Blender units), in Blender's
    vertex order; ``triangles`` ``(m, 3) int64`` indices into ``vertices``;
    ``notes``: things the user should know (evaluated modifiers, transforms).
    """

    name: str
    vertices: np.ndarray
    triangles: np.ndarray
    notes: list[str] = field(default_factory=list)

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])


def _positions(me: bpy.types.Mesh) -> np.ndarray:
    """``(n, 3) float32`` vertex positions of a mesh datablock."""
    buf = np.empty(len(me.vertices) * 3, dtype=np.float32)
    if len(buf):
        me.attributes["position"].data.foreach_get("vector", buf)
    return buf.reshape(-1, 3)


def _triangles(me: bpy.types.Mesh) -> np.ndarray:
    """``(m, 3) int64`` loop triangles (Blender's own triangulation of its polygons)."""
    me.calc_loop_triangles()
    buf = np.empty(len(me.loop_triangles) * 3, dtype=np.int32)
    if len(buf):
        me.loop_triangles.foreach_get("vertices", buf)
    return buf.reshape(-1, 3).astype(np.int64)


def has_unapplied_transform(obj: bpy.types.Object, tol: float = 1e-6) -> bool:
    """True when the world matrix rotates, scales or shears (a translation alone is harmless)."""
    m = np.array(obj.matrix_world, dtype=np.float64)
    return not np.allclose(m[:3, :3], np.eye(3), atol=tol)


def read_object(obj: bpy.types.Object, depsgraph=None) -> MeshArrays:
    """Read a mesh object's world-space geometry (main thread only).

    Objects with enabled modifiers are read through the evaluated mesh (``depsgraph``
    required) when the modifiers keep the vertex count, so results still land on the
    object's own vertices; modifiers that add or remove vertices are refused.
    Raises :class:`NRPInputError` for non-mesh objects and Edit Mode.
    """
    if obj.type != "MESH":
        raise NRPInputError(
            f"'{obj.name}' is {type_phrase(obj.type)}, not a mesh. Fix: select mesh objects only "
            "(or convert it: Object > Convert > Mesh)."
        )
    if obj.mode == "EDIT":
        raise NRPInputError(
            f"'{obj.name}' is in Edit Mode, where mesh data cannot be read or written. "
            "Fix: press Tab to return to Object Mode."
        )
    notes: list[str] = []
    me = obj.data
    n = len(me.vertices)
    if n == 0:
        raise NRPInputError(f"'{obj.name}' has no vertices. Fix: select a mesh that has geometry.")
    active_mods = [m for m in obj.modifiers if m.show_viewport]
    if active_mods and depsgraph is not None:
        changing = [m.name for m in active_mods if m.type not in _TOPOLOGY_KEEPING]
        ev = obj.evaluated_get(depsgraph)
        tmp = ev.to_mesh()
        try:
            if len(tmp.vertices) != n:
                raise NRPInputError(
                    f"'{obj.name}' has modifiers that change its vertex count ({', '.join(changing) or 'modifier stack'}: "
                    f"{n} -> {len(tmp.vertices)} vertices), so results could not be stored on its vertices. "
                    "Fix: apply the modifiers (Ctrl-A > Apply All) or disable them in the viewport."
                )
            V = _positions(tmp)
            T = _triangles(tmp)
        finally:
            ev.to_mesh_clear()
        notes.append(
            f"'{obj.name}': used the evaluated mesh (modifiers {', '.join(m.name for m in active_mods)} "
            "applied for matching; results are stored on the original vertices)"
        )
    else:
        V = _positions(me)
        T = _triangles(me)
    if has_unapplied_transform(obj):
        notes.append(
            f"'{obj.name}' has an unapplied rotation/scale; matched its world-space shape "
            "(Object > Apply > Rotation & Scale silences this)"
        )
    M = np.array(obj.matrix_world, dtype=np.float64)
    Vw = V.astype(np.float64) @ M[:3, :3].T + M[:3, 3]
    return MeshArrays(obj.name, Vw, T, notes)


# ----------------------------------------------------------------- attributes
def _get_or_create(me: bpy.types.Mesh, name: str):
    data_type, domain = NRP_ATTRIBUTES[name][:2]
    a = me.attributes.get(name)
    if a is not None and (a.data_type != data_type or a.domain != domain):
        me.attributes.remove(a)
        a = None
    if a is None:
        if data_type == "FLOAT_COLOR":
            a = me.color_attributes.new(name=name, type=data_type, domain=domain)
        else:
            a = me.attributes.new(name=name, type=data_type, domain=domain)
    return a


def write_attribute(me: bpy.types.Mesh, name: str, values: np.ndarray) -> None:
    """Write one nrp attribute; ``values`` ``(n,)`` or ``(n, 4)`` for ``nrp_color``."""
    _, _, key, dtype, width = NRP_ATTRIBUTES[name]
    arr = np.ascontiguousarray(values, dtype=dtype).reshape(-1)
    if arr.size != len(me.vertices) * width:
        raise ValueError(f"{name}: {arr.size} values for {len(me.vertices)} vertices x {width}")
    _get_or_create(me, name).data.foreach_set(key, arr)


def read_attribute(me: bpy.types.Mesh, name: str) -> np.ndarray | None:
    """An nrp attribute as ``(n,)`` / ``(n, 4)`` array (its stored dtype), or None."""
    a = me.attributes.get(name)
    if a is None:
        return None
    _, _, key, dtype, width = NRP_ATTRIBUTES[name]
    buf = np.empty(len(a.data) * width, dtype=dtype)
    a.data.foreach_get(key, buf)
    return buf.reshape(-1, width) if width > 1 else buf


def write_results(
    obj: bpy.types.Object,
    *,
    color: np.ndarray,
    match: np.ndarray,
    confidence: np.ndarray,
    part: np.ndarray,
    partner: str,
    method: str,
) -> None:
    """Write all four nrp attributes and the partner property, and show ``nrp_color``."""
    me = obj.data
    write_attribute(me, "nrp_color", color)
    write_attribute(me, "nrp_match", match)
    write_attribute(me, "nrp_confidence", confidence)
    write_attribute(me, "nrp_part", part)
    obj["nrp_partner"] = str(partner)
    obj["nrp_method"] = str(method)
    ca = me.color_attributes
    c = ca.get("nrp_color")
    ca.active_color = c
    ca.render_color_index = ca.find("nrp_color")
    me.update()


#: What the Deformation Report and Transfer Edit write, removed by Clear too.
NRP_EXTRA_ATTRIBUTES = ("nrp_displacement", "nrp_deform_color", "nrp_edit")
NRP_EXTRA_PROPS = ("nrp_deform_summary",)


def clear_results(obj: bpy.types.Object, everything: bool = False) -> int:
    """Remove nrp attributes and properties from ``obj``; returns how many were removed.

    ``everything`` also removes the Deformation Report's and Transfer Edit's outputs."""
    removed = 0
    if obj.type == "MESH":
        me = obj.data
        for name in tuple(NRP_ATTRIBUTES) + (NRP_EXTRA_ATTRIBUTES if everything else ()):
            a = me.attributes.get(name)
            if a is not None:
                me.attributes.remove(a)
                removed += 1
        me.update()
    for key in NRP_OBJECT_PROPS + (NRP_EXTRA_PROPS if everything else ()):
        if key in obj.keys():
            del obj[key]
            removed += 1
    return removed


# ------------------------------------------------------------ undo on failure
@dataclass
class _Snapshot:
    attributes: dict[str, np.ndarray]
    props: dict[str, object]
    active_color: str | None
    render_color_index: int


def check_writable(obj: bpy.types.Object) -> None:
    """Refuse (before any work) a mesh whose ``nrp_*`` names hold other types: they are the user's."""
    me = obj.data
    for name, (data_type, domain, *_rest) in NRP_ATTRIBUTES.items():
        a = me.attributes.get(name)
        if a is not None and (a.data_type, a.domain) != (data_type, domain):
            raise NRPInputError(
                f"'{obj.name}' has an attribute '{name}' of type {a.data_type}/{a.domain}, "
                f"but nrp writes {data_type}/{domain}. Fix: rename or remove it "
                "(Object Data properties > Attributes), or run NRP > Clear."
            )


def snapshot(obj: bpy.types.Object) -> _Snapshot:
    """What :func:`write_results` may change on ``obj``, to put back on failure."""
    check_writable(obj)
    me = obj.data
    attrs = {name: read_attribute(me, name) for name in NRP_ATTRIBUTES if me.attributes.get(name) is not None}
    props = {k: obj[k] for k in NRP_OBJECT_PROPS if k in obj.keys()}
    ca = me.color_attributes
    return _Snapshot(attrs, props, ca.active_color_name or None, ca.render_color_index)


def restore(obj: bpy.types.Object, snap: _Snapshot) -> None:
    """Put ``obj`` back as :func:`snapshot` saw it (nrp attributes, props, active colour)."""
    clear_results(obj)
    me = obj.data
    for name, values in snap.attributes.items():
        write_attribute(me, name, values)
    for k, v in snap.props.items():
        obj[k] = v
    ca = me.color_attributes
    if snap.active_color and ca.get(snap.active_color) is not None:
        ca.active_color = ca.get(snap.active_color)
    if 0 <= snap.render_color_index < len(ca):
        ca.render_color_index = snap.render_color_index
    me.update()


# ------------------------------------------------------- generic point attributes
#: data_type -> (foreach key, numpy dtype, values per element) for transferable types
POINT_TYPES = {
    "FLOAT": ("value", np.float32, 1),
    "INT": ("value", np.int32, 1),
    "FLOAT_VECTOR": ("vector", np.float32, 3),
    "FLOAT_COLOR": ("color", np.float32, 4),
    "BYTE_COLOR": ("color", np.float32, 4),
    "FLOAT2": ("vector", np.float32, 2),
    "BOOLEAN": ("value", bool, 1),
}


def read_point_attribute(me: bpy.types.Mesh, name: str) -> tuple[np.ndarray, str]:
    """A POINT attribute as ``(n, width)`` array and its data_type; clear error otherwise."""
    a = me.attributes.get(name)
    if a is None:
        raise NRPInputError(
            f"'{me.name}' has no attribute '{name}'. Fix: pick one listed under "
            "Object Data properties > Attributes / Color Attributes."
        )
    if a.domain != "POINT" or a.data_type not in POINT_TYPES:
        raise NRPInputError(
            f"attribute '{name}' is {a.data_type} on {a.domain}; NRP transfers per-vertex (POINT) "
            f"attributes of types {', '.join(POINT_TYPES)}. Fix: convert it (Mesh > Convert Attribute)."
        )
    key, dtype, width = POINT_TYPES[a.data_type]
    buf = np.empty(len(a.data) * width, dtype=dtype)
    a.data.foreach_get(key, buf)
    return buf.reshape(-1, width), a.data_type


def write_point_attribute(me: bpy.types.Mesh, name: str, data_type: str, values: np.ndarray) -> None:
    """Get-or-create a POINT attribute of ``data_type`` and fill it with ``(n, width)`` values."""
    key, dtype, width = POINT_TYPES[data_type]
    a = me.attributes.get(name)
    if a is not None and (a.data_type != data_type or a.domain != "POINT"):
        me.attributes.remove(a)
        a = None
    if a is None:
        coll = me.color_attributes if data_type in ("FLOAT_COLOR", "BYTE_COLOR") else me.attributes
        a = coll.new(name=name, type=data_type, domain="POINT")
    a.data.foreach_set(key, np.ascontiguousarray(values, dtype=dtype).reshape(-1))
    me.update()


def pull_values(values: np.ndarray, match: np.ndarray) -> np.ndarray:
    """``out[i] = values[match[i]]``, zeros where ``match[i] < 0``: ``(n, w)`` from ``(n_ref, w)``."""
    out = np.zeros((match.shape[0],) + values.shape[1:], dtype=values.dtype)
    ok = match >= 0
    out[ok] = values[match[ok]]
    return out


# ------------------------------------------------------------ transfer payloads
def read_polygons(me: bpy.types.Mesh) -> tuple[np.ndarray, np.ndarray]:
    """``(corner_verts (c,) int64, loop_totals (p,) int64)``: the polygons in Blender's loop
    order, as :func:`nrp_core.mesh.make_shape` takes them (so ``Shape.face_corners`` are loop ids)."""
    cv = np.empty(len(me.loops), dtype=np.int32)
    tot = np.empty(len(me.polygons), dtype=np.int32)
    if len(cv):
        me.loops.foreach_get("vertex_index", cv)
    if len(tot):
        me.polygons.foreach_get("loop_total", tot)
    return cv.astype(np.int64), tot.astype(np.int64)


def rest_positions(obj: bpy.types.Object, key_name: str | None = None) -> np.ndarray:
    """``(n, 3) float64`` world-space positions of the mesh itself (no modifiers), or of
    shape key ``key_name``."""
    me = obj.data
    buf = np.empty(len(me.vertices) * 3, dtype=np.float32)
    if key_name is None:
        me.vertices.foreach_get("co", buf)
    else:
        me.shape_keys.key_blocks[key_name].data.foreach_get("co", buf)
    M = np.array(obj.matrix_world, dtype=np.float64)
    return buf.reshape(-1, 3).astype(np.float64) @ M[:3, :3].T + M[:3, 3]


def read_color_attribute(me: bpy.types.Mesh, name: str) -> tuple[np.ndarray, str]:
    """A colour attribute as per-vertex ``(n, 4) float64`` linear RGBA and its data_type.

    CORNER colours are averaged over each vertex's corners."""
    a = me.color_attributes.get(name)
    if a is None:
        have = ", ".join(c.name for c in me.color_attributes) or "none"
        raise NRPInputError(
            f"'{me.name}' has no colour attribute '{name}' (it has: {have}). Fix: paint one "
            "(Vertex Paint) or pick one listed under Object Data properties > Color Attributes."
        )
    buf = np.empty(len(a.data) * 4, dtype=np.float32)
    a.data.foreach_get("color", buf)
    c = buf.reshape(-1, 4).astype(np.float64)
    if a.domain == "CORNER":
        cv, _ = read_polygons(me)
        n = len(me.vertices)
        cnt = np.maximum(np.bincount(cv, minlength=n), 1)
        c = np.stack([np.bincount(cv, weights=c[:, j], minlength=n) for j in range(4)], 1) / cnt[:, None]
    elif a.domain != "POINT":
        raise NRPInputError(
            f"colour attribute '{name}' is on the {a.domain} domain. Fix: use a vertex or face-corner colour attribute."
        )
    return c, a.data_type


def write_color_attribute(me: bpy.types.Mesh, name: str, data_type: str, values: np.ndarray) -> None:
    """Get-or-create a POINT colour attribute and make it the active and rendered one."""
    ca = me.color_attributes
    a = ca.get(name)
    if a is not None and (a.domain != "POINT" or a.data_type != data_type):
        ca.remove(a)
        a = None
    if a is None:
        a = ca.new(name=name, type=data_type, domain="POINT")
    a.data.foreach_set("color", np.ascontiguousarray(values, dtype=np.float32).reshape(-1))
    ca.active_color = ca.get(name)
    ca.render_color_index = ca.find(name)
    me.update()


def read_uv(me: bpy.types.Mesh, name: str) -> np.ndarray:
    """UV map ``name`` as per-loop ``(n_loops, 2) float64``."""
    uv = me.uv_layers.get(name)
    if uv is None:
        have = ", ".join(u.name for u in me.uv_layers) or "none"
        raise NRPInputError(
            f"'{me.name}' has no UV map '{name}' (it has: {have}). Fix: unwrap it "
            "(Edit Mode > U > Smart UV Project) or pick one under Object Data properties > UV Maps."
        )
    buf = np.empty(len(me.loops) * 2, dtype=np.float32)
    if len(buf):
        uv.data.foreach_get("uv", buf)
    return buf.reshape(-1, 2).astype(np.float64)


def write_uv(me: bpy.types.Mesh, name: str, values: np.ndarray) -> None:
    """Get-or-create UV map ``name`` from per-loop ``(n_loops, 2)`` values and make it active."""
    uv = me.uv_layers.get(name) or me.uv_layers.new(name=name)
    uv.data.foreach_set("uv", np.ascontiguousarray(values, dtype=np.float32).reshape(-1))
    me.uv_layers.active = me.uv_layers.get(name)
    me.update()


def image_pixels(image: bpy.types.Image) -> np.ndarray:
    """``(H, W, 4) float64`` RGBA, row 0 at the TOP (v = 1), as nrp_core.transfer.texture samples it."""
    w, h = image.size
    if w == 0 or h == 0:
        raise NRPInputError(
            f"image '{image.name}' has no pixels (missing file?). Fix: reload it (Image > Reload) "
            "or pick another image."
        )
    buf = np.empty(w * h * 4, dtype=np.float32)
    image.pixels.foreach_get(buf)
    return buf.reshape(h, w, 4)[::-1].astype(np.float64)


def new_image(name: str, pixels_top_first: np.ndarray) -> bpy.types.Image:
    """A new float image from ``(H, W, 4)`` RGBA (row 0 at the top)."""
    h, w = pixels_top_first.shape[:2]
    img = bpy.data.images.new(name, width=w, height=h, alpha=True, float_buffer=True)
    img.pixels.foreach_set(np.ascontiguousarray(pixels_top_first[::-1], dtype=np.float32).reshape(-1))
    img.pack()
    return img

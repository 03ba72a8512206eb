"""Transfer Colours / UVs / Texture / Edit / Attribute and the Deformation report.

Same three steps as :mod:`.tasks` (read on the main thread, compute without bpy, write
on the main thread with everything put back on failure).

Selection: the ACTIVE mesh is the SOURCE (the one that holds the work); the other
selected meshes receive it, each through its own ``nrp_match`` (which maps its
vertices to the source's: the TARGET -> SOURCE direction a pull-back needs), so each
must have been matched to the source (``nrp_partner`` = the source's name), as Match
(source active) and Find Parts (query active) leave them. ``all_matches`` sends the
source's work to every mesh in the scene whose partner it is, selected or not: one
call after Find Parts reaches every part found.

A target may hold several parts (Find Parts): each part (``nrp_part`` label) is
transferred on its own sub-mesh, so the surface-point refinement never mixes parts.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from nrp_core.errors import NRPInputError
from nrp_core.scene_calls import sub_progress

from . import colors, mesh_io
from nrp_core.palette import heat_colors
from .tasks import ProgressFn, _cache_env

PRECISION_ITEMS = [
    ("surface", "Surface", "Interpolate at surface points on the source (smooth; default)"),
    ("vertex", "Vertex", "Copy the value of the matched source vertex"),
]


@dataclass
class _Mesh:
    """One object's arrays for transfer: world positions and polygons (Blender loop order)."""

    name: str
    vertices: np.ndarray  # (n, 3) float64 world
    corner_verts: np.ndarray  # (c,) int64
    loop_totals: np.ndarray  # (p,) int64
    matrix: np.ndarray  # (4, 4) world matrix

    @property
    def n(self) -> int:
        return len(self.vertices)

    def shape(self):
        from nrp_core.mesh import make_shape

        return make_shape(self.vertices, (self.corner_verts, self.loop_totals), name=self.name)


@dataclass
class _Target:
    mesh: _Mesh
    match: np.ndarray  # (n,) int64 source vertex per vertex, -1 none
    part: np.ndarray  # (n,) int64 part label, -1 none
    confidence: np.ndarray  # (n,) float32


@dataclass
class _Piece:
    """One part of a target as its own sub-mesh."""

    verts: np.ndarray  # (k,) target vertex ids
    loops: np.ndarray  # (c,) target loop ids of the sub-mesh's corners, in its corner order
    shape: Any
    match: np.ndarray  # (k,) source vertex per sub-vertex


def _read_mesh(context, ob, positions: np.ndarray | None = None) -> _Mesh:
    if positions is None:
        positions = mesh_io.read_object(ob, context.evaluated_depsgraph_get()).vertices
    cv, tot = mesh_io.read_polygons(ob.data)
    return _Mesh(ob.name, positions, cv, tot, np.array(ob.matrix_world, dtype=np.float64))


def transfer_selection(context, all_matches: bool) -> tuple[Any, list]:
    """``(source object, [target objects])`` or :class:`NRPInputError` saying what to fix."""
    hint = ("select the mesh(es) to receive, then Shift-click the source mesh so it is active "
            "(they must have been matched to it: Match or Find Parts with the source active)")
    if context.mode != "OBJECT":
        raise NRPInputError("NRP works in Object Mode. Fix: press Tab to return to Object Mode")
    src = context.active_object
    if src is None or src.type != "MESH" or not src.select_get():
        raise NRPInputError(f"No active source mesh. Fix: {hint}")
    if all_matches:
        targets = [o for o in context.scene.objects if o.type == "MESH" and o != src
                   and o.get("nrp_partner") == src.name and "nrp_match" in o.data.attributes]
        if not targets:
            raise NRPInputError(f"No mesh in the scene is matched to '{src.name}'. Fix: run Match or Find Parts "
                                f"with '{src.name}' active first")
    else:
        targets = [o for o in context.selected_objects if o != src]
        if not targets:
            raise NRPInputError(f"Only the source '{src.name}' is selected. Fix: {hint}; or turn on 'All Matches'")
        for o in targets:
            if o.type != "MESH":
                raise NRPInputError(f"'{o.name}' is {mesh_io.type_phrase(o.type)}, not a mesh. Fix: {hint}")
            if "nrp_match" not in o.data.attributes or not o.get("nrp_partner"):
                raise NRPInputError(f"'{o.name}' has no match yet. Fix: run Match with '{src.name}' active first")
            if o.get("nrp_partner") != src.name:
                raise NRPInputError(f"'{o.name}' was matched to '{o['nrp_partner']}', not to the active '{src.name}'. "
                                    f"Fix: make '{o['nrp_partner']}' active, or run Match with '{src.name}' active")
    for o in [src] + targets:
        if o.mode == "EDIT":
            raise NRPInputError(f"'{o.name}' is in Edit Mode. Fix: press Tab to return to Object Mode")
    return src, sorted(targets, key=lambda o: o.name)


def _problem(fn, *args) -> str | None:
    try:
        fn(*args)
    except NRPInputError as exc:
        return str(exc)
    return None


def _scene_all_matches(context) -> bool:
    settings = getattr(context.scene, "nrp", None)
    return bool(getattr(settings, "transfer_all_matches", False))


def _read_target(context, ob, n_source: int, positions=None) -> _Target:
    me = ob.data
    match = mesh_io.read_attribute(me, "nrp_match").astype(np.int64)
    if len(match) != len(me.vertices) or match.max(initial=-1) >= n_source:
        raise NRPInputError(f"'{ob.name}': its nrp_match does not fit the source (one of them was edited since "
                            "matching). Fix: run Match (or Find Parts) again")
    part = mesh_io.read_attribute(me, "nrp_part")
    part = np.where(match >= 0, 0, -1) if part is None else np.where(match >= 0, part.astype(np.int64), -1)
    conf = mesh_io.read_attribute(me, "nrp_confidence")
    conf = np.where(match >= 0, 1.0, 0.0).astype(np.float32) if conf is None else conf
    mesh = _read_mesh(context, ob, positions)
    if len(mesh.loop_totals) == 0:  # nothing to carry onto: say so instead of finishing with no change
        raise NRPInputError(f"'{ob.name}' is a point cloud (no faces), but a transfer needs a surface to carry onto. "
                            "Fix: reconstruct a surface first, or select a mesh with faces")
    return _Target(mesh, match, part, conf)


def split_pieces(t: _Target) -> list[_Piece]:
    """One sub-mesh per part label: the polygons whose corners all carry that label."""
    from nrp_core.mesh import make_shape

    m = t.mesh
    starts = np.cumsum(m.loop_totals) - m.loop_totals  # first loop of each polygon; empty without polygons
    poly_of_loop = np.repeat(np.arange(len(m.loop_totals)), m.loop_totals)
    lab_c = t.part[m.corner_verts]
    # a polygon's label when all its corners agree, else -1
    lo = np.minimum.reduceat(lab_c, starts) if len(starts) else np.zeros(0, np.int64)
    hi = np.maximum.reduceat(lab_c, starts) if len(starts) else np.zeros(0, np.int64)
    plab = np.where(lo == hi, lo, -1)
    out = []
    for lab in np.unique(plab[plab >= 0]):
        polys = plab == lab
        loops = np.flatnonzero(polys[poly_of_loop])
        verts, inv = np.unique(m.corner_verts[loops], return_inverse=True)
        if len(verts) < 4:
            continue
        shape = make_shape(m.vertices[verts], (inv.reshape(-1), m.loop_totals[polys]), name=f"{m.name}:part{lab}")
        out.append(_Piece(verts, loops, shape, t.match[verts]))
    return out


class _TransferTask:
    """Shared machinery; subclasses read their payload, transfer it and write it."""

    label = "Transfer"
    HINT = "select the mesh(es) to receive, then Shift-click the source mesh so it is active"

    def __init__(self, context, *, all_matches: bool = False, precision: str = "surface",
                 cache_dir: str | None = None, **options) -> None:
        if precision not in ("surface", "vertex"):
            raise NRPInputError(f"unknown precision '{precision}'. Fix: use 'surface' or 'vertex'.")
        problem = self.input_problem(context, all_matches=all_matches, options=options)
        if problem:
            raise NRPInputError(problem)
        src, targets = transfer_selection(context, all_matches)
        self.precision, self.cache_dir, self.options = precision, cache_dir, options
        self.notes: list[str] = []
        self.read_payload(context, src)  # may replace source positions (edit: the basis)
        self.source = _read_mesh(context, src, getattr(self, "source_positions", None))
        self.targets = [_read_target(context, o, self.source.n, self.target_positions(o)) for o in targets]
        for o in [src] + targets:
            if mesh_io._has_unapplied_transform(o):
                self.notes.append(f"'{o.name}' has an unapplied rotation/scale; transferred on its world-space shape")

    @classmethod
    def input_problem(cls, context, all_matches: bool | None = None, options: dict | None = None) -> str | None:
        """Why this transfer cannot run in ``context`` (the poll message, and the task's error), or None.

        ``all_matches`` / ``options`` None (a poll: the operator's properties are not known
        there): the selection passes when either All Matches setting would work, and only
        inputs no property can supply are checked (no UV map at all, no shape key, ...)."""
        if all_matches is None:
            wanted = _scene_all_matches(context)
            problem = _problem(transfer_selection, context, wanted)
            if problem and _problem(transfer_selection, context, not wanted) is not None:
                return problem  # neither setting works
        else:
            problem = _problem(transfer_selection, context, all_matches)
            if problem:
                return problem
        payload = cls.source_problem(context.active_object, options)
        if payload:  # the selection's problem first when there is one (its fix comes first)
            return problem or payload
        return None  # (a selection only the other All Matches setting fits: the run decides)

    @classmethod
    def source_problem(cls, src, options: dict | None) -> str | None:
        """What the source lacks for this transfer (``options`` None: only what no option can supply)."""
        return None

    # subclass hooks
    def read_payload(self, context, src) -> None:
        raise NotImplementedError

    def target_positions(self, ob):
        return None

    def transfer_piece(self, source_shape, piece: _Piece, points) -> Any:
        raise NotImplementedError

    def write(self, ob, target: _Target, pieces: list[tuple[_Piece, Any]]) -> Callable[[], None]:
        """Write on ``ob``; return a function that undoes exactly that write."""
        raise NotImplementedError

    def message(self, n: int) -> str:
        raise NotImplementedError

    # steps
    def compute(self, progress: ProgressFn) -> dict[str, Any]:
        from nrp_core.transfer import surface_points_for

        t0 = time.perf_counter()
        src_shape = self.source.shape()
        out = {}
        for i, t in enumerate(self.targets):
            cb = sub_progress(progress, i, len(self.targets), f"{self.source.name} -> {t.mesh.name}")
            pieces = split_pieces(t)
            res = []
            for j, p in enumerate(pieces):
                cb(j / max(len(pieces), 1), f"part {j + 1} of {len(pieces)}")
                with _cache_env(self.cache_dir):
                    pts = surface_points_for(p.match, src_shape, p.shape, precision=self.precision)
                    res.append((p, self.transfer_piece(src_shape, p, pts)))
            out[t.mesh.name] = res
        progress(1.0, "done")
        return {"pieces": out, "seconds": time.perf_counter() - t0}

    def apply(self, context, result: dict[str, Any]) -> dict[str, Any]:
        objs = []
        for t in self.targets:
            ob = context.scene.objects.get(t.mesh.name)
            if ob is None or ob.type != "MESH" or len(ob.data.vertices) != t.mesh.n:
                raise NRPInputError(f"'{t.mesh.name}' was deleted or edited while NRP was running; nothing was "
                                    "written. Fix: run it again.")
            if ob.mode == "EDIT":
                raise NRPInputError(f"'{t.mesh.name}' was switched to Edit Mode while NRP was running; nothing was "
                                    "written. Fix: press Tab to return to Object Mode and run it again.")
            objs.append((ob, t))
        undo: list[Callable[[], None]] = []
        try:
            for ob, t in objs:
                undo.append(self.write(ob, t, result["pieces"][t.mesh.name]))
        except BaseException:
            for u in reversed(undo):
                u()
            raise
        matched = [float((t.match >= 0).mean()) for t in self.targets]
        confs = [float(t.confidence[t.match >= 0].mean()) if (t.match >= 0).any() else 0.0 for t in self.targets]
        return {"seconds": result["seconds"], "matched_fraction": float(np.mean(matched)),
                "mean_confidence": float(np.mean(confs)), "objects": len(objs), "message": self.message(len(objs))}

    # helper for subclasses: assemble per-vertex values (n, d) from pieces; NaN where none
    def gather(self, t: _Target, pieces, width: int, fallback: np.ndarray | None) -> np.ndarray:
        out = np.full((t.mesh.n, width), np.nan)
        for p, vals in pieces:
            out[p.verts] = np.asarray(vals, dtype=np.float64).reshape(len(p.verts), width)
        if fallback is not None:  # matched vertices outside every piece (or dropped by repairs): vertex precision
            miss = ~np.all(np.isfinite(out), axis=1) & (t.match >= 0)
            out[miss] = fallback.reshape(len(fallback), width)[t.match[miss]]
        return out


# ------------------------------------------------------------------- fields
class _FieldTask(_TransferTask):
    """Per-vertex values (n_source, d) interpolated at surface points."""

    field: np.ndarray

    def transfer_piece(self, source_shape, piece, points):
        from nrp_core.transfer import transfer_field

        return transfer_field(piece.match, source_shape, piece.shape, self.field, points=points)


class ColorsTask(_FieldTask):
    label = "Transfer Colours"

    @classmethod
    def source_problem(cls, src, options):
        ca = src.data.color_attributes
        if len(ca) == 0 or (options is not None and not (options.get("color_name") or ca.active_color_name)):
            return (f"'{src.name}' has no colour attribute. Fix: paint one (Vertex Paint mode) or add one "
                    "under Object Data properties > Color Attributes")
        return None

    def read_payload(self, context, src) -> None:
        name = self.options.get("color_name") or src.data.color_attributes.active_color_name
        self.name = name
        self.field, self.data_type = mesh_io.read_color_attribute(src.data, name)

    def write(self, ob, t, pieces):
        me = ob.data
        ca = me.color_attributes
        old = ca.get(self.name)
        keep = None
        if old is not None and old.domain == "POINT" and old.data_type == self.data_type:
            keep = mesh_io.read_color_attribute(me, self.name)[0]
        active, render = ca.active_color_name, ca.render_color_index
        snapshot = None if old is None else (old.domain, old.data_type, _read_raw_color(old))
        vals = self.gather(t, pieces, 4, self.field)
        base = keep if keep is not None else np.tile(colors.UNMATCHED.astype(np.float64), (t.mesh.n, 1))
        vals = np.where(np.isfinite(vals), vals, base)
        mesh_io.write_color_attribute(me, self.name, self.data_type, vals)

        def undo():
            a = ca.get(self.name)
            if a is not None:
                ca.remove(a)
            if snapshot is not None:
                dom, dt, raw = snapshot
                a = ca.new(name=self.name, type=dt, domain=dom)
                a.data.foreach_set("color", raw)
            if active and ca.get(active) is not None:
                ca.active_color = ca.get(active)
            if 0 <= render < len(ca):
                ca.render_color_index = render
        return undo

    def message(self, n):
        return f"carried colours '{self.name}' to {n} mesh(es)"


def _read_raw_color(a) -> np.ndarray:
    buf = np.empty(len(a.data) * 4, dtype=np.float32)
    a.data.foreach_get("color", buf)
    return buf


class AttributeTask(_FieldTask):
    """Any POINT attribute; integers and booleans are copied at vertex precision."""

    label = "Transfer Attribute"

    @classmethod
    def source_problem(cls, src, options):
        if options is None:  # the attribute is a property: only the run knows it
            return None
        name = options.get("attribute", "")
        if not name or name.startswith(".") or name in mesh_io.NRP_ATTRIBUTES or name == "position":
            return (f"'{name}' cannot be transferred. Fix: name a point attribute of the source mesh "
                    "(not position, not nrp_*), e.g. a weight or a colour attribute, or a vertex group")
        if src.data.attributes.get(name) is None and src.vertex_groups.get(name) is None:
            return (f"'{src.name}' has no attribute or vertex group '{name}'. Fix: pick one listed under Object Data "
                    "properties > Attributes / Color Attributes / Vertex Groups")
        return None

    def read_payload(self, context, src) -> None:
        name = self.options.get("attribute", "")
        self.name = name
        values, self.data_type = mesh_io.read_point_attribute(src.data, name)
        self.field = values.astype(np.float64)
        if self.data_type in ("INT", "BOOLEAN"):
            self.precision = "vertex"

    def write(self, ob, t, pieces):
        me = ob.data
        old = me.attributes.get(self.name)
        snap = None
        if old is not None and old.domain == "POINT" and old.data_type in mesh_io._POINT_TYPES:
            snap = mesh_io.read_point_attribute(me, self.name)
        elif old is not None:
            raise NRPInputError(f"'{ob.name}' already has an attribute '{self.name}' of type {old.data_type}/"
                                f"{old.domain}. Fix: rename or remove it first")
        w = self.field.shape[1]
        vals = self.gather(t, pieces, w, self.field)
        base = snap[0].astype(np.float64) if snap is not None and snap[0].shape[1] == w else np.zeros((t.mesh.n, w))
        vals = np.where(np.isfinite(vals), vals, base)
        if self.data_type == "INT":
            vals = np.rint(vals)
        mesh_io.write_point_attribute(me, self.name, self.data_type, vals)

        def undo():
            a = me.attributes.get(self.name)
            if a is not None:
                me.attributes.remove(a)
            if snap is not None:
                mesh_io.write_point_attribute(me, self.name, snap[1], snap[0])
        return undo

    def message(self, n):
        return f"carried '{self.name}' to {n} mesh(es) ({self.precision} precision)"


# ---------------------------------------------------------------------- UVs
class UVsTask(_TransferTask):
    label = "Transfer UVs"

    @classmethod
    def source_problem(cls, src, options):
        uvs = src.data.uv_layers
        if len(uvs) == 0 or (options is not None and not (options.get("uv_name") or uvs.active)):
            return f"'{src.name}' has no UV map. Fix: unwrap it first (Edit Mode > U > Smart UV Project)"
        return None

    def read_payload(self, context, src) -> None:
        me = src.data
        name = self.options.get("uv_name") or (me.uv_layers.active.name if me.uv_layers.active else "")
        self.name = name
        self.uv = mesh_io.read_uv(me, name)

    def transfer_piece(self, source_shape, piece, points):
        from nrp_core.transfer.uv import transfer_uvs

        return transfer_uvs(piece.match, source_shape, piece.shape, self.uv, points=points)

    def target_loop_uvs(self, t: _Target, pieces) -> np.ndarray:
        """``(n_loops, 2)`` transferred UVs per target loop (NaN where none)."""
        out = np.full((len(t.mesh.corner_verts), 2), np.nan)
        for p, uv in pieces:
            out[p.loops] = uv[: len(p.loops)]
        return out

    def write(self, ob, t, pieces):
        me = ob.data
        existed = me.uv_layers.get(self.name) is not None
        old = mesh_io.read_uv(me, self.name) if existed else None
        old_active = me.uv_layers.active.name if me.uv_layers.active else None
        vals = self.target_loop_uvs(t, pieces)
        vals = np.where(np.isfinite(vals), vals, old if old is not None else 0.0)
        mesh_io.write_uv(me, self.name, vals)

        def undo():
            if existed:
                mesh_io.write_uv(me, self.name, old)
            elif me.uv_layers.get(self.name) is not None:
                me.uv_layers.remove(me.uv_layers[self.name])
            if old_active and me.uv_layers.get(old_active) is not None:
                me.uv_layers.active = me.uv_layers[old_active]
        return undo

    def message(self, n):
        return f"carried UV map '{self.name}' to {n} mesh(es)"


class TextureTask(UVsTask):
    """Bake the source's image into each target's own UV layout through the transferred UVs."""

    label = "Transfer Texture"

    @classmethod
    def source_problem(cls, src, options):
        import bpy

        problem = super().source_problem(src, options)
        if problem:
            return problem
        name = (options or {}).get("image_name") or _material_image(src)
        if options is None:  # any image could be named by the operator's image_name
            ok = bool(name) or any(im.type not in ("RENDER_RESULT", "COMPOSITING") for im in bpy.data.images)
        else:
            ok = bool(name) and bpy.data.images.get(name) is not None
        if not ok:
            return (f"No image to transfer from '{src.name}'" + (f" ('{name}' does not exist)" if name else "")
                    + ". Fix: give its material an Image Texture node, or name the image in the panel")
        return None

    def read_payload(self, context, src) -> None:
        import bpy

        super().read_payload(context, src)
        img = bpy.data.images[self.options.get("image_name") or _material_image(src)]
        self.image_name = img.name
        self.image = mesh_io.image_pixels(img)
        size = int(self.options.get("size") or 0)
        self.size = (size, size) if size > 0 else self.image.shape[:2]

    def target_positions(self, ob):
        return None

    def _target_uv(self, ob) -> np.ndarray:
        me = ob.data
        name = self.options.get("target_uv_name") or (me.uv_layers.active.name if me.uv_layers.active else "")
        if not name:
            raise NRPInputError(f"'{ob.name}' has no UV map of its own to bake into. Fix: unwrap it (Edit Mode > U > "
                                "Smart UV Project), or use Transfer UVs instead")
        self.__dict__.setdefault("target_uv_names", {})[ob.name] = name  # the material's UV Map node uses it
        return mesh_io.read_uv(me, name)

    def __init__(self, context, **kw) -> None:
        super().__init__(context, **kw)
        self.target_uvs = {t.mesh.name: self._target_uv(context.scene.objects[t.mesh.name]) for t in self.targets}

    def compute(self, progress):
        from nrp_core.transfer.texture import bake_texture

        res = super().compute(lambda f, m: progress(0.8 * f, m))
        images = {}
        for t in self.targets:
            own = self.target_uvs[t.mesh.name]
            img = np.zeros(self.size + (4,))
            cov = np.zeros(self.size, dtype=bool)
            for p, uv in res["pieces"][t.mesh.name]:
                fc = p.shape.face_corners  # (m, 3) sub-corner ids
                baked, c = bake_texture(own[p.loops][fc], uv[fc], self.image, self.size)
                img[c], cov[c] = baked[c], True
            img[~cov, 3] = 0.0
            images[t.mesh.name] = (img, float(cov.mean()))
        progress(1.0, "done")
        res["images"] = images
        return res

    def write(self, ob, t, pieces):
        import bpy

        img, _ = self._result_images[t.mesh.name]
        name = f"{ob.name}_{self.image_name}"
        new = mesh_io.new_image(name, img)
        old_prop = ob.get("nrp_texture")
        ob["nrp_texture"] = new.name
        unwire = None
        try:
            unwire = wire_texture(ob, new, self.target_uv_names[ob.name])
        finally:
            if unwire is None:  # the wiring failed: this write is put back here
                _undo_image(ob, new, old_prop)

        def undo():
            unwire()
            _undo_image(ob, new, old_prop)
        return undo

    def apply(self, context, result):
        self._result_images = result["images"]
        summary = super().apply(context, result)
        cov = np.mean([c for _, c in result["images"].values()])
        summary["message"] += f" ({100 * cov:.0f}% of the texels covered)"
        return summary

    def message(self, n):
        return f"baked '{self.image_name}' into {n} mesh(es)' own UVs"


def _undo_image(ob, image, old_prop) -> None:
    import bpy

    if image.name in bpy.data.images:
        bpy.data.images.remove(image)
    if old_prop is None:
        if "nrp_texture" in ob.keys():
            del ob["nrp_texture"]
    else:
        ob["nrp_texture"] = old_prop


#: Names of what :func:`wire_texture` makes: the material's custom property and its nodes.
TEXTURE_MATERIAL_TAG = "nrp_texture_material"
TEXTURE_NODE, UV_NODE = "NRP Texture", "NRP UV Map"


def wire_texture(ob, image, uv_name: str) -> Callable[[], None]:
    """Show ``image`` on ``ob`` through its UV map ``uv_name``; return a function that undoes it.

    The first material slot gets (object-level link, so the mesh's own materials stay
    as they were) a material ``"<object> NRP Texture"``: UV Map node -> Image Texture
    node -> Principled BSDF Base Color. A second transfer onto the same object updates
    that material's image and UV map instead of making another."""
    import bpy

    slots = ob.material_slots
    cur = slots[0].material if len(slots) else None
    if cur is not None and cur.get(TEXTURE_MATERIAL_TAG) and cur.node_tree is not None \
            and cur.node_tree.nodes.get(TEXTURE_NODE) is not None:
        tex, uvn = cur.node_tree.nodes[TEXTURE_NODE], cur.node_tree.nodes.get(UV_NODE)
        old = (tex.image, uvn.uv_map if uvn is not None else None)
        tex.image = image
        if uvn is not None:
            uvn.uv_map = uv_name

        def undo_update():
            tex.image = old[0]
            if uvn is not None:
                uvn.uv_map = old[1]
        return undo_update

    from .viewport import new_node_material

    mat = new_node_material(f"{ob.name} NRP Texture")
    try:
        mat[TEXTURE_MATERIAL_TAG] = True
        nt = mat.node_tree
        bsdf = next((n for n in nt.nodes if n.type == "BSDF_PRINCIPLED"), None)
        if bsdf is None:
            bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
            out = next((n for n in nt.nodes if n.type == "OUTPUT_MATERIAL"), None) or nt.nodes.new("ShaderNodeOutputMaterial")
            nt.links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
        tex = nt.nodes.new("ShaderNodeTexImage")
        tex.name = tex.label = TEXTURE_NODE
        tex.image = image
        tex.location = (bsdf.location.x - 320, bsdf.location.y)
        uvn = nt.nodes.new("ShaderNodeUVMap")
        uvn.name = uvn.label = UV_NODE
        uvn.uv_map = uv_name
        uvn.location = (tex.location.x - 220, tex.location.y)
        nt.links.new(uvn.outputs["UV"], tex.inputs["Vector"])
        nt.links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
        if len(slots) == 0:
            ob.data.materials.append(mat)

            def undo_new():
                ob.data.materials.clear()  # it had none (pop would leave the object an empty slot)
                bpy.data.materials.remove(mat)
            return undo_new
        slot = slots[0]
        old_link = slot.link
        slot.link = "OBJECT"
        old_obj_mat = slot.material  # the object-level material (None unless one was set)
        slot.material = mat
    except BaseException:
        bpy.data.materials.remove(mat)
        raise

    def undo_slot():
        slot.material = old_obj_mat
        slot.link = old_link
        bpy.data.materials.remove(mat)
    return undo_slot


def _material_image(ob) -> str:
    for slot in ob.material_slots:
        mat = slot.material
        if mat is not None and mat.node_tree is not None:
            for node in mat.node_tree.nodes:
                if node.type == "TEX_IMAGE" and node.image is not None:
                    return node.image.name
    return ""


# --------------------------------------------------------------------- edit
class EditTask(_TransferTask):
    """A source shape key (minus its reference key) re-oriented in each target's local frames."""

    label = "Transfer Edit"

    @classmethod
    def source_problem(cls, src, options):
        me = src.data
        if me.shape_keys is None or len(me.shape_keys.key_blocks) < 2:
            return (f"'{src.name}' has no shape key to transfer. Fix: add one (Object Data > Shape Keys > +), "
                    "sculpt the edit into it, and run again")
        return None

    def read_payload(self, context, src) -> None:
        me = src.data
        name = self.options.get("shape_key") or (src.active_shape_key.name if src.active_shape_key else "")
        kb = me.shape_keys.key_blocks.get(name)
        if kb is None or kb == kb.relative_key:
            raise NRPInputError(f"'{name}' is not an edit shape key of '{src.name}' (the basis holds no edit). "
                                "Fix: make the edited shape key active, or name it in the panel")
        self.name = kb.name
        self.source_positions = mesh_io.rest_positions(src, kb.relative_key.name)
        self.field = mesh_io.rest_positions(src, kb.name) - self.source_positions  # world offsets
        self.output = self.options.get("output", "SHAPE_KEY")
        if self.output not in ("SHAPE_KEY", "ATTRIBUTE"):
            raise NRPInputError(f"unknown output '{self.output}'. Fix: use SHAPE_KEY or ATTRIBUTE")

    def target_positions(self, ob):
        return mesh_io.rest_positions(ob)

    def transfer_piece(self, source_shape, piece, points):
        from nrp_core.transfer import transfer_field

        return transfer_field(piece.match, source_shape, piece.shape, self.field, offsets=True,
                              scale_by_size=bool(self.options.get("scale_by_size", False)), points=points)

    def write(self, ob, t, pieces):
        world = np.nan_to_num(self.gather(t, pieces, 3, None), nan=0.0)
        local = world @ np.linalg.inv(t.mesh.matrix[:3, :3]).T
        me = ob.data
        if self.output == "ATTRIBUTE":
            existed = me.attributes.get("nrp_edit")
            if existed is not None and (existed.data_type, existed.domain) != ("FLOAT_VECTOR", "POINT"):
                raise NRPInputError(f"'{ob.name}' has an attribute 'nrp_edit' of another type. Fix: rename or remove it")
            old = mesh_io.read_point_attribute(me, "nrp_edit")[0] if existed is not None else None
            mesh_io.write_point_attribute(me, "nrp_edit", "FLOAT_VECTOR", local)

            def undo():
                if old is None:
                    me.attributes.remove(me.attributes["nrp_edit"])
                else:
                    mesh_io.write_point_attribute(me, "nrp_edit", "FLOAT_VECTOR", old)
            return undo
        created_basis = me.shape_keys is None
        if created_basis:
            ob.shape_key_add(name="Basis", from_mix=False)
        kb = me.shape_keys.key_blocks.get(self.name)
        old = None
        if kb is not None:
            old = np.empty(t.mesh.n * 3, np.float32)
            kb.data.foreach_get("co", old)
        else:
            kb = ob.shape_key_add(name=self.name, from_mix=False)
        basis = np.empty(t.mesh.n * 3, np.float32)
        kb.relative_key.data.foreach_get("co", basis)
        kb.data.foreach_set("co", (basis.reshape(-1, 3) + local).astype(np.float32).reshape(-1))
        key_name = kb.name
        me.update()

        def undo():
            blocks = me.shape_keys.key_blocks
            if old is not None:
                blocks[key_name].data.foreach_set("co", old)
            else:
                ob.shape_key_remove(blocks[key_name])
                if created_basis:
                    ob.shape_key_clear()
            me.update()
        return undo

    def message(self, n):
        what = f"shape key '{self.name}'" if self.output == "SHAPE_KEY" else "attribute nrp_edit"
        return f"carried the edit '{self.name}' to {n} mesh(es) as {what}"


# ------------------------------------------------------------- vertex groups
def read_vertex_weights(ob, names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """``(weights (n, G) float64, member (n, G) bool)`` of ``ob``'s vertex groups ``names``
    (a vertex outside a group: weight 0, not a member; a missing group: all 0)."""
    me = ob.data
    col = {ob.vertex_groups[nm].index: j for j, nm in enumerate(names) if ob.vertex_groups.get(nm) is not None}
    W = np.zeros((len(me.vertices), len(names)))
    M = np.zeros((len(me.vertices), len(names)), dtype=bool)
    if col:
        for v in me.vertices:
            for g in v.groups:
                j = col.get(g.group)
                if j is not None:
                    W[v.index, j] = g.weight
                    M[v.index, j] = True
    return W, M


def _add_weights(vg, ids: np.ndarray, weights: np.ndarray) -> None:
    """``vg.add`` once per distinct weight (REPLACE)."""
    if not len(ids):
        return
    w = np.asarray(weights, dtype=np.float32)
    order = np.argsort(w, kind="stable")
    w, ids = w[order], np.asarray(ids)[order]
    bounds = np.concatenate([[0], np.flatnonzero(np.diff(w)) + 1, [len(w)]]).tolist()
    ids, w = ids.tolist(), w.tolist()
    for a, b in zip(bounds[:-1], bounds[1:]):
        vg.add(ids[a:b], w[a], "REPLACE")


def vertex_group_names(src, name: str = "") -> list[str]:
    return [name] if name else [vg.name for vg in src.vertex_groups]


class VertexGroupsTask(_FieldTask):
    """Vertex groups (skin weights) carried by name; the weights interpolated like any field.

    As Blender's Data Transfer (vertex group weights, by name) does: a group missing on
    the target is created; a matched vertex with a weight above 0 is assigned with it; a
    matched vertex already in the group gets its new weight even when that is 0; other
    vertices are not added. Unmatched target vertices keep what they had.
    """

    label = "Transfer Vertex Groups"

    @classmethod
    def source_problem(cls, src, options):
        if len(src.vertex_groups) == 0:
            return (f"'{src.name}' has no vertex groups. Fix: add one (Object Data properties > Vertex Groups > +) "
                    "or weight-paint it, then run again")
        name = (options or {}).get("group", "")
        if name and src.vertex_groups.get(name) is None:
            have = ", ".join(f"'{g.name}'" for g in list(src.vertex_groups)[:8])
            return f"'{src.name}' has no vertex group '{name}' (it has {have}). Fix: name one of them, or leave it empty for all"
        return None

    def read_payload(self, context, src) -> None:
        self.groups = vertex_group_names(src, self.options.get("group", ""))
        self.field = read_vertex_weights(src, self.groups)[0]

    def write(self, ob, t, pieces):
        vals = np.clip(self.gather(t, pieces, len(self.groups), self.field), 0.0, 1.0)  # NaN stays NaN
        old_w, old_m = read_vertex_weights(ob, self.groups)
        existed = [ob.vertex_groups.get(nm) is not None for nm in self.groups]
        active = ob.vertex_groups.active_index
        written = []

        def undo():
            for j, nm in reversed(written):
                vg = ob.vertex_groups.get(nm)
                if vg is None:
                    continue
                if not existed[j]:
                    ob.vertex_groups.remove(vg)
                    continue
                vg.remove(list(range(t.mesh.n)))
                ids = np.flatnonzero(old_m[:, j])
                _add_weights(vg, ids, old_w[ids, j])
            if 0 <= active < len(ob.vertex_groups):
                ob.vertex_groups.active_index = active

        try:
            for j, nm in enumerate(self.groups):
                vg = ob.vertex_groups.get(nm) or ob.vertex_groups.new(name=nm)
                written.append((j, vg.name))
                w = vals[:, j]
                ok = np.isfinite(w)
                put = ok & ((w > 0) | old_m[:, j])
                ids = np.flatnonzero(put)
                _add_weights(vg, ids, w[ids])
        except BaseException:
            undo()
            raise
        ob.data.update()
        return undo

    def message(self, n):
        what = f"vertex group '{self.groups[0]}'" if len(self.groups) == 1 else f"{len(self.groups)} vertex groups"
        return f"carried {what} to {n} mesh(es) ({self.precision} precision)"


def task_for_attribute(src, name: str):
    """Transfer Attribute's task: a vertex group when ``name`` is one and no attribute is."""
    if src is not None and src.type == "MESH" and name and src.data.attributes.get(name) is None \
            and src.vertex_groups.get(name) is not None:
        return VertexGroupsTask
    return AttributeTask


# ---------------------------------------------------------------- deformation
class DeformTask:
    """How each selected matched mesh moved into its partner: ``nrp_displacement`` and a heat map.

    Writes on each selected mesh that has ``nrp_match``: ``nrp_displacement`` (FLOAT,
    POINT, model units, 0 where unmatched) and ``nrp_deform_color`` (FLOAT_COLOR,
    POINT: blue = still, red = the largest displacement or the tolerance, grey unmatched).
    """

    label = "Deformation"
    HINT = "select the matched mesh(es) (after Match)"

    def __init__(self, context, *, align: str = "rigid", tolerance: float = 0.0, cache_dir=None) -> None:
        if context.mode != "OBJECT":
            raise NRPInputError("NRP works in Object Mode. Fix: press Tab to return to Object Mode")
        obs = [o for o in context.selected_objects if o.type == "MESH"]
        obs = [o for o in obs if "nrp_match" in o.data.attributes and o.get("nrp_partner")]
        if not obs:
            raise NRPInputError("No selected mesh has a match yet. Fix: run NRP > Match first, then select the matched mesh(es)")
        self.align, self.tolerance = align, float(tolerance)
        self.notes: list[str] = []
        self.jobs = []
        self.confidences: list[float] = []
        dg = context.evaluated_depsgraph_get()
        for o in sorted(obs, key=lambda o: o.name):
            p = context.scene.objects.get(o["nrp_partner"])
            if p is None or p.type != "MESH":
                raise NRPInputError(f"'{o.name}' was matched to '{o['nrp_partner']}', which is not in the scene. "
                                    "Fix: run Match again")
            for ob in (o, p):
                if ob.mode == "EDIT":
                    raise NRPInputError(f"'{ob.name}' is in Edit Mode. Fix: press Tab to return to Object Mode")
            match = mesh_io.read_attribute(o.data, "nrp_match").astype(np.int64)
            if match.max(initial=-1) >= len(p.data.vertices):
                raise NRPInputError(f"'{o.name}': its match points past the end of '{p.name}' (edited since). "
                                    "Fix: run Match again")
            for name in ("nrp_displacement", "nrp_deform_color"):
                a = o.data.attributes.get(name)
                want = ("FLOAT", "POINT") if name == "nrp_displacement" else ("FLOAT_COLOR", "POINT")
                if a is not None and (a.data_type, a.domain) != want:
                    raise NRPInputError(f"'{o.name}' has an attribute '{name}' of type {a.data_type}/{a.domain}. "
                                        "Fix: rename or remove it")
            conf = mesh_io.read_attribute(o.data, "nrp_confidence")
            self.confidences.append(float(conf[match >= 0].mean()) if conf is not None and (match >= 0).any() else 0.0)
            self.jobs.append((mesh_io.read_object(o, dg), mesh_io.read_object(p, dg), match))

    def compute(self, progress: ProgressFn) -> dict[str, Any]:
        from nrp_core.deform import deformation_report
        from nrp_core.mesh import make_shape

        t0 = time.perf_counter()
        reports = {}
        for i, (s, t, match) in enumerate(self.jobs):
            progress(i / len(self.jobs), f"{s.name} -> {t.name}")
            rep = deformation_report(make_shape(s.vertices, s.triangles, name=s.name),
                                     make_shape(t.vertices, t.triangles, name=t.name), match, align=self.align,
                                     tolerance=self.tolerance if self.tolerance > 0 else None)
            reports[s.name] = rep
        progress(1.0, "done")
        return {"reports": reports, "seconds": time.perf_counter() - t0}

    def apply(self, context, result) -> dict[str, Any]:
        undo = []
        try:
            for name, rep in result["reports"].items():
                ob = context.scene.objects.get(name)
                if ob is None or len(ob.data.vertices) != len(rep.magnitude):
                    raise NRPInputError(f"'{name}' was deleted or edited while NRP was running; nothing was written. "
                                        "Fix: run it again.")
                undo.append(_write_deformation(ob, rep, self.tolerance))
        except BaseException:
            for u in reversed(undo):
                u()
            raise
        reps = list(result["reports"].values())
        first = reps[0]
        mag = first.summary["magnitude"]
        line = (f"'{first.summary['source']}': displacement mean {mag.get('mean', 0):.3g}, p95 {mag.get('p95', 0):.3g}, "
                f"max {mag.get('max', 0):.3g}")
        if first.tolerance is not None:
            tol = first.tolerance
            line += f"; tolerance {tol['tolerance']:.3g}: " + ("passed" if tol["passed"] else f"{tol['n_failed']} vertices over")
        context.scene.nrp.last_deform_summary = line
        return {"seconds": result["seconds"], "matched_fraction": float(np.mean([r.summary["matched_fraction"] for r in reps])),
                "mean_confidence": float(np.mean(self.confidences)), "objects": len(reps), "message": line}


def _write_deformation(ob, rep, tolerance: float) -> Callable[[], None]:
    me = ob.data
    snap = {n: (mesh_io.read_point_attribute(me, n) if me.attributes.get(n) is not None else None)
            for n in ("nrp_displacement", "nrp_deform_color")}
    ca = me.color_attributes
    active = ca.active_color_name
    mag = rep.magnitude
    vmax = tolerance if tolerance > 0 else float(np.nanmax(mag)) if np.isfinite(mag).any() else 1.0
    mesh_io.write_point_attribute(me, "nrp_displacement", "FLOAT", np.nan_to_num(mag, nan=0.0)[:, None])
    mesh_io.write_color_attribute(me, "nrp_deform_color", "FLOAT_COLOR", heat_colors(mag, vmax))
    ob["nrp_deform_summary"] = str({k: rep.summary["magnitude"].get(k) for k in ("mean", "p95", "max")})

    def undo():
        for n, s in snap.items():
            a = me.attributes.get(n)
            if a is not None:
                me.attributes.remove(a)
            if s is not None:
                mesh_io.write_point_attribute(me, n, s[1], s[0])
        if active and ca.get(active) is not None:
            ca.active_color = ca.get(active)
        if "nrp_deform_summary" in ob.keys():
            del ob["nrp_deform_summary"]
    return undo

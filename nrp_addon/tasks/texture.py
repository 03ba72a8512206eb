"""Transfer Texture: the source's image baked into each target's own UV layout.

read (main thread): the source's UV map and image pixels (h, w, 4) float, and each target's
own UV map (n_loops, 2); compute (worker thread): the UVs of :mod:`.uvs` carried onto each
target piece, then :func:`nrp_core.transfer.texture.bake_texture` into a new image
(h', w', 4) per target with its texel coverage; apply (main thread): a new image per target,
shown through a material of its own (:func:`wire_texture`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from nrp_core.errors import NRPInputError

from .. import mesh_io
from .transfer import TransferData
from .uvs import UVPayload, UVsTask

#: Names of what :func:`wire_texture` makes: the material's custom property and its nodes.
TEXTURE_MATERIAL_TAG = "nrp_texture_material"
TEXTURE_NODE, UV_NODE = "NRP Texture", "NRP UV Map"


@dataclass(kw_only=True)
class TexturePayload(UVPayload):
    """The UV payload plus the image: ``image_name``, ``image`` (h, w, 4) float pixels (top row
    first), output ``size`` (h', w'); per target name its own UV map's name and (n_loops, 2) UVs."""

    image_name: str
    image: np.ndarray
    size: tuple[int, int]
    target_uv_names: dict[str, str] = field(default_factory=dict)
    target_uvs: dict[str, np.ndarray] = field(default_factory=dict)


def material_image(ob) -> str:
    """The name of the first image of an Image Texture node in ``ob``'s materials, or ""."""
    for slot in ob.material_slots:
        mat = slot.material
        if mat is not None and mat.node_tree is not None:
            for node in mat.node_tree.nodes:
                if node.type == "TEX_IMAGE" and node.image is not None:
                    return node.image.name
    return ""


class TextureTask(UVsTask):
    """Bake the source's image into each target's own UV layout through the transferred UVs."""

    label = "Transfer Texture"

    @classmethod
    def source_problem(cls, src, options):
        import bpy

        problem = super().source_problem(src, options)
        if problem:
            return problem
        name = (options or {}).get("image_name") or material_image(src)
        if options is None:  # any image could be named by the operator's image_name
            ok = bool(name) or any(im.type not in ("RENDER_RESULT", "COMPOSITING") for im in bpy.data.images)
        else:
            ok = bool(name) and bpy.data.images.get(name) is not None
        if not ok:
            return (
                f"No image to transfer from '{src.name}'"
                + (f" ('{name}' does not exist)" if name else "")
                + ". Fix: give its material an Image Texture node, or name the image in the panel"
            )
        return None

    def read_payload(self, context, src) -> TexturePayload:
        import bpy

        uv = super().read_payload(context, src)
        img = bpy.data.images[self.options.get("image_name") or material_image(src)]
        image = mesh_io.image_pixels(img)
        size = int(self.options.get("size") or 0)
        return TexturePayload(
            name=uv.name, uv=uv.uv, image_name=img.name, image=image, size=(size, size) if size > 0 else image.shape[:2]
        )

    def read(self, context) -> TransferData:
        data = super().read(context)
        p = data.payload
        for t in data.targets:
            me = context.scene.objects[t.mesh.name].data
            name = self.options.get("target_uv_name") or (me.uv_layers.active.name if me.uv_layers.active else "")
            if not name:
                raise NRPInputError(
                    f"'{t.mesh.name}' has no UV map of its own to bake into. Fix: unwrap it (Edit Mode > "
                    "U > Smart UV Project), or use Transfer UVs instead"
                )
            p.target_uv_names[t.mesh.name] = name  # the material's UV Map node uses it
            p.target_uvs[t.mesh.name] = mesh_io.read_uv(me, name)
        return data

    def compute(self, data, progress):
        """The UV transfer, then ``images``: {target name: ((h', w', 4) float64 pixels, covered fraction)}."""
        from nrp_core.transfer.texture import bake_texture

        p = data.payload
        res = super().compute(data, lambda f, m: progress(0.8 * f, m))
        images = {}
        for t in data.targets:
            own = p.target_uvs[t.mesh.name]
            img = np.zeros(tuple(p.size) + (4,))
            cov = np.zeros(p.size, dtype=bool)
            for piece, uv in res["pieces"][t.mesh.name]:
                fc = piece.shape.face_corners  # (m, 3) sub-corner ids
                baked, c = bake_texture(own[piece.loops][fc], uv[fc], p.image, p.size)
                img[c], cov[c] = baked[c], True
            img[~cov, 3] = 0.0
            images[t.mesh.name] = (img, float(cov.mean()))
        progress(1.0, "done")
        res["images"] = images
        return res

    def write(self, ob, t, data, result):
        img, _ = result["images"][t.mesh.name]
        name = f"{ob.name}_{data.payload.image_name}"
        new = mesh_io.new_image(name, img)
        old_prop = ob.get("nrp_texture")
        ob["nrp_texture"] = new.name
        unwire = None
        try:
            unwire = wire_texture(ob, new, data.payload.target_uv_names[ob.name])
        finally:
            if unwire is None:  # the wiring failed: this write is put back here
                undo_image(ob, new, old_prop)

        def undo():
            unwire()
            undo_image(ob, new, old_prop)

        return undo

    def apply(self, context, data, result):
        summary = super().apply(context, data, result)
        cov = np.mean([c for _, c in result["images"].values()])
        summary.message += f" ({100 * cov:.0f}% of the texels covered)"
        return summary

    def message(self, data, n):
        return f"baked '{data.payload.image_name}' into {n} mesh(es)' own UVs"


def undo_image(ob, image, old_prop) -> None:
    """Remove ``image`` and put ``ob``'s ``nrp_texture`` property back to ``old_prop`` (None: none)."""
    import bpy

    if image.name in bpy.data.images:
        bpy.data.images.remove(image)
    if old_prop is None:
        if "nrp_texture" in ob.keys():
            del ob["nrp_texture"]
    else:
        ob["nrp_texture"] = old_prop


def wire_texture(ob, image, uv_name: str) -> Callable[[], None]:
    """Show ``image`` on ``ob`` through its UV map ``uv_name``; return a function that undoes it.

    The first material slot gets (object-level link, so the mesh's own materials stay
    as they were) a material ``"<object> NRP Texture"``: UV Map node -> Image Texture
    node -> Principled BSDF Base Color. A second transfer onto the same object updates
    that material's image and UV map instead of making another."""
    import bpy

    slots = ob.material_slots
    cur = slots[0].material if len(slots) else None
    if (
        cur is not None
        and cur.get(TEXTURE_MATERIAL_TAG)
        and cur.node_tree is not None
        and cur.node_tree.nodes.get(TEXTURE_NODE) is not None
    ):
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

    from ..viewport import new_node_material

    mat = new_node_material(f"{ob.name} NRP Texture")
    try:
        mat[TEXTURE_MATERIAL_TAG] = True
        nt = mat.node_tree
        bsdf = next((n for n in nt.nodes if n.type == "BSDF_PRINCIPLED"), None)
        if bsdf is None:
            bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
            out = next((n for n in nt.nodes if n.type == "OUTPUT_MATERIAL"), None) or nt.nodes.new(
                "ShaderNodeOutputMaterial"
            )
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

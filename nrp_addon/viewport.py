"""Show a result at once: the 3D Viewport's shading and the NRP colour material.

After Match, Find Parts and Solve Puzzle, :func:`show_result` makes ``nrp_color`` the
active colour attribute of every mesh written and makes every open 3D Viewport show
it: a viewport in Solid (or Wireframe) shading switches to Solid with attribute
colours (``color_type`` ``'VERTEX'``, shown as "Attribute" in Blender's UI); when a
viewport is in Material Preview or Rendered shading, the meshes get the NRP colour
material (an object-level override of their first slot: the mesh's own materials stay
untouched). Headless (no window) there is no viewport: only the active colour
attribute is set; renders use the material (:func:`assign_material`, as
``headless.render_png`` does).

The Viewport / Material buttons (``nrp.show_colors`` / ``nrp.color_material``) use
the same functions to switch back and forth.
"""

from __future__ import annotations

import warnings

import bpy

MATERIAL_NAME = "NRP Colours"
COLOR_ATTRIBUTE = "nrp_color"


def view3d_spaces(context) -> list:
    """The 3D Viewport spaces of every open window (none headless without a window)."""
    wm = getattr(context, "window_manager", None)
    screens = [w.screen for w in wm.windows if w.screen is not None] if wm is not None else []
    if not screens and getattr(context, "screen", None) is not None:
        screens = [context.screen]
    return [s for scr in screens for a in scr.areas if a.type == "VIEW_3D" for s in a.spaces if s.type == "VIEW_3D"]


def new_node_material(name: str) -> bpy.types.Material:
    """A new material with a node tree (the default Principled BSDF -> Material Output)."""
    mat = bpy.data.materials.new(name)
    if mat.node_tree is None:  # Blender < 5.0: node trees are opt-in (use_nodes is deprecated in 5.0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            mat.use_nodes = True
    return mat


def nrp_material() -> bpy.types.Material:
    """A material that renders the ``nrp_color`` attribute (created once per file)."""
    mat = bpy.data.materials.get(MATERIAL_NAME)
    if mat is None:
        mat = new_node_material(MATERIAL_NAME)
        nt = mat.node_tree
        bsdf = next(n for n in nt.nodes if n.type == "BSDF_PRINCIPLED")
        attr = nt.nodes.new("ShaderNodeVertexColor")
        attr.layer_name = COLOR_ATTRIBUTE
        attr.location = (bsdf.location.x - 300, bsdf.location.y)
        nt.links.new(attr.outputs["Color"], bsdf.inputs["Base Color"])
        bsdf.inputs["Roughness"].default_value = 0.6
    return mat


def has_material(ob) -> bool:
    mat = bpy.data.materials.get(MATERIAL_NAME)
    return mat is not None and any(sl.material == mat for sl in ob.material_slots)


def assign_material(objects) -> None:
    """Give each mesh the NRP colour material (first slot, object-level link) unless it has it."""
    mat = nrp_material()
    for ob in objects:
        if has_material(ob):
            continue
        slots = ob.material_slots
        if len(slots) == 0:
            ob.data.materials.append(mat)
        else:  # object-level override: the mesh's own materials stay untouched
            slots[0].link = "OBJECT"
            slots[0].material = mat


def remove_material(objects) -> None:
    mat = bpy.data.materials.get(MATERIAL_NAME)
    for ob in objects:
        for i, sl in enumerate(ob.material_slots):
            if mat is not None and sl.material == mat:
                if sl.link == "OBJECT":
                    sl.material = None
                    sl.link = "DATA"
                else:
                    ob.data.materials.pop(index=i)
                    if len(ob.data.materials) == 0:
                        ob.data.materials.clear()  # pop alone leaves the object an empty slot
                break


def activate_color(objects, name: str = COLOR_ATTRIBUTE) -> None:
    """Make ``name`` the active (viewport) and render colour attribute where the mesh has it."""
    for ob in objects:
        ca = ob.data.color_attributes
        a = ca.get(name)
        if a is not None:
            ca.active_color = a
            ca.render_color_index = ca.find(name)


def show_attribute_shading(spaces) -> None:
    """Solid shading with attribute colours in each space."""
    for s in spaces:
        s.shading.type = "SOLID"
        s.shading.color_type = "VERTEX"


def shows_attributes(space) -> bool:
    return space.shading.type == "SOLID" and space.shading.color_type == "VERTEX"


def show_result(context, objects) -> str:
    """Make ``nrp_color`` visible on ``objects`` (objects or names) right away.

    Returns what was done: ``"solid"`` (viewports switched to attribute colours),
    ``"material"`` (a viewport shows materials: the NRP material assigned), both joined
    by ``+``, or ``"none"`` (no viewport, e.g. headless: only the active colour set)."""
    obs = []
    for o in objects or ():
        ob = bpy.data.objects.get(o) if isinstance(o, str) else o
        if ob is not None and ob.type == "MESH" and ob.data.color_attributes.get(COLOR_ATTRIBUTE) is not None:
            obs.append(ob)
    if not obs:
        return "none"
    activate_color(obs)
    spaces = view3d_spaces(context)
    done = []
    solid = [s for s in spaces if s.shading.type in ("SOLID", "WIREFRAME")]
    if solid:
        show_attribute_shading(solid)
        done.append("solid")
    if any(s.shading.type in ("MATERIAL", "RENDERED") for s in spaces):
        assign_material(obs)
        done.append("material")
    return "+".join(done) or "none"

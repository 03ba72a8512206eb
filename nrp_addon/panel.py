"""The "NRP" tab of the 3D Viewport sidebar (N) and the Object > NRP menu (so F3 finds the operators)."""

import bpy


class VIEW3D_PT_nrp(bpy.types.Panel):
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "NRP"
    bl_label = "Non-Rigid Puzzles"
    bl_context = "objectmode"

    def draw(self, context):
        layout = self.layout
        s = context.scene.nrp

        box = layout.box()
        box.label(text="Match: selected -> active", icon="UV_SYNC_SELECT")
        box.prop(s, "mode")
        op = box.operator("nrp.match", icon="PLAY")
        op.mode = s.mode

        box = layout.box()
        box.label(text="Find Parts: active part in selected", icon="VIEWZOOM")
        box.prop(s, "parts_k")
        box.operator("nrp.find_parts").k = s.parts_k
        layout.operator("nrp.solve_puzzle", icon="MOD_BUILD")

        box = layout.box()
        box.label(text="Transfer: active -> matched", icon="PASTEDOWN")
        row = box.row(align=True)
        row.prop(s, "transfer_precision", text="")
        row.prop(s, "transfer_all_matches", toggle=True)
        col = box.column(align=True)
        ops = (
            col.operator("nrp.transfer_colors", icon="COLOR"),
            col.operator("nrp.transfer_uvs", icon="UV"),
            col.operator("nrp.transfer_texture", icon="TEXTURE"),
            col.operator("nrp.transfer_edit", icon="SHAPEKEY_DATA"),
            col.operator("nrp.transfer_vertex_groups", icon="GROUP_VERTEX"),
        )
        for op in ops:
            op.all_matches, op.precision = s.transfer_all_matches, s.transfer_precision
        row = box.row(align=True)
        row.prop(s, "transfer_attribute", text="")
        op = row.operator("nrp.transfer", text="Attribute")
        op.attribute, op.all_matches, op.precision = s.transfer_attribute, s.transfer_all_matches, s.transfer_precision

        box = layout.box()
        box.label(text="Deformation: selected -> partner", icon="MOD_SIMPLEDEFORM")
        row = box.row(align=True)
        row.prop(s, "deform_align", text="")
        row.prop(s, "deform_tolerance")
        box.operator("nrp.deform", icon="MOD_DISPLACE")
        if s.last_deform_summary:
            box.label(text=s.last_deform_summary, icon="INFO")

        row = layout.row(align=True)
        row.operator("nrp.show_colors", icon="SHADING_SOLID", text="Viewport")
        row.operator("nrp.color_material", icon="MATERIAL", text="Material")
        layout.operator("nrp.clear", icon="TRASH")

        if s.last_operator:
            box = layout.box()
            col = box.column(align=True)
            col.label(text=f"{s.last_operator}: {s.last_seconds:.1f} s", icon="INFO")
            col.label(
                text=f"matched {100 * s.last_matched_fraction:.0f}%, "
                f"confidence {s.last_mean_confidence:.2f}"
                + (f", quality {s.last_quality:.2f}" if s.last_quality >= 0 else "")
            )
            if s.last_message:
                col.label(text=s.last_message)
            for line in s.last_notes.splitlines()[:3]:
                col.label(text=line, icon="ERROR")


class VIEW3D_MT_nrp(bpy.types.Menu):
    bl_label = "NRP"
    bl_idname = "VIEW3D_MT_nrp"

    def draw(self, context):
        layout = self.layout
        layout.operator("nrp.match")
        layout.operator("nrp.find_parts")
        layout.operator("nrp.solve_puzzle")
        layout.operator("nrp.transfer_colors")
        layout.operator("nrp.transfer_uvs")
        layout.operator("nrp.transfer_texture")
        layout.operator("nrp.transfer_edit")
        layout.operator("nrp.transfer_vertex_groups")
        layout.operator("nrp.transfer")
        layout.operator("nrp.deform")
        layout.separator()
        layout.operator("nrp.show_colors")
        layout.operator("nrp.color_material")
        layout.operator("nrp.clear")


def _menu_entry(self, context):
    self.layout.menu(VIEW3D_MT_nrp.bl_idname)


CLASSES = (VIEW3D_PT_nrp, VIEW3D_MT_nrp)


def register() -> None:
    for c in CLASSES:
        bpy.utils.register_class(c)
    bpy.types.VIEW3D_MT_object.append(_menu_entry)


def unregister() -> None:
    bpy.types.VIEW3D_MT_object.remove(_menu_entry)
    for c in reversed(CLASSES):
        bpy.utils.unregister_class(c)

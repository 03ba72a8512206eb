"""Per-scene settings and the status line of the last result (``scene.nrp``)."""

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty, StringProperty

from nrp_core.modes import MATCH_MODES

MODE_ITEMS = [
    ("auto", "Automatic", "Decide between full and partial matching from the shapes"),
    ("full", "Full", "Both meshes show the whole object"),
    ("partial", "Partial", "The source is a part of the reference (cut, scan, piece)"),
    ("partial2partial", "Partial to Partial", "Both meshes are parts that overlap somewhere"),
]
assert tuple(item[0] for item in MODE_ITEMS) == MATCH_MODES, "the panel's modes must be nrp_core.modes.MATCH_MODES"


class NRPSceneSettings(bpy.types.PropertyGroup):
    """Settings the panel shows and passes to the operators, plus the last result."""

    mode: EnumProperty(
        name="Mode", items=MODE_ITEMS, default="auto", description="Full or partial matching, or decide automatically"
    )
    parts_k: IntProperty(
        name="Parts", default=0, min=0, max=64, description="How many copies of the query part to find (0 = automatic)"
    )
    transfer_attribute: StringProperty(
        name="Attribute",
        default="",
        description="Point attribute (or vertex group) of the source to carry to the matched meshes",
    )
    transfer_all_matches: BoolProperty(
        name="All Matches",
        default=False,
        description="Transfer to every mesh matched to the active one (e.g. all parts "
        "Find Parts found), selected or not",
    )
    transfer_precision: EnumProperty(
        name="Precision",
        default="surface",
        items=[
            ("surface", "Surface", "Interpolate at surface points (smooth)"),
            ("vertex", "Vertex", "Copy the matched vertex's value"),
        ],
    )
    deform_align: EnumProperty(
        name="Align",
        default="rigid",
        items=[
            ("none", "None", "Objects where they are"),
            ("rigid", "Rigid", "Best rotation and translation first"),
            ("similarity", "Similarity", "Also a uniform scale"),
        ],
    )
    deform_tolerance: FloatProperty(
        name="Tolerance", default=0.0, min=0.0, description="Allowed displacement in scene units (0 = no verdict)"
    )
    last_deform_summary: StringProperty(name="Deformation", default="")
    # status line of the last successful run
    last_operator: StringProperty(name="Last run", default="")
    last_seconds: FloatProperty(name="Time (s)", default=0.0, precision=2)
    last_matched_fraction: FloatProperty(name="Matched", default=0.0, subtype="FACTOR", min=0.0, max=1.0)
    last_mean_confidence: FloatProperty(name="Mean confidence", default=0.0, subtype="FACTOR", min=0.0, max=1.0)
    last_quality: FloatProperty(
        name="Map quality",
        default=-1.0,
        min=-1.0,
        max=1.0,
        description="How far the last full map can be trusted (0 to 1; -1: not scored)",
    )
    last_message: StringProperty(name="Message", default="")
    last_notes: StringProperty(name="Notes", default="", description="Warnings of the last run, one per line")


CLASSES = (NRPSceneSettings,)


def register() -> None:
    for c in CLASSES:
        bpy.utils.register_class(c)
    bpy.types.Scene.nrp = PointerProperty(type=NRPSceneSettings)


def unregister() -> None:
    del bpy.types.Scene.nrp
    for c in reversed(CLASSES):
        bpy.utils.unregister_class(c)

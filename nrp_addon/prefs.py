"""Add-on preferences: where nrp_core keeps its cache (eigenbases, descriptors)."""

import bpy
from bpy.props import BoolProperty, StringProperty

ADDON_PACKAGE = __package__  # "nrp_addon" from a checkout, "bl_ext.<repo>.nrp" when installed


class NRPPreferences(bpy.types.AddonPreferences):
    bl_idname = ADDON_PACKAGE

    cache_dir: StringProperty(
        name="Cache directory", subtype="DIR_PATH", default="",
        description="Where eigenbases and descriptors are cached (empty: $NRP_CACHE_DIR or the per-user cache folder)")
    use_cache: BoolProperty(name="Use cache", default=True,
                            description="Reuse eigenbases and descriptors of meshes seen before")

    def draw(self, context):
        layout = self.layout
        layout.prop(self, "use_cache")
        row = layout.row()
        row.enabled = self.use_cache
        row.prop(self, "cache_dir")


def cache_dir(context) -> str | None:
    """The cache directory to pass to nrp_core for this run, or None for its default.

    With caching switched off, a fresh temporary directory per run is used, so
    nothing from earlier runs is read.
    """
    addon = context.preferences.addons.get(ADDON_PACKAGE)
    prefs = getattr(addon, "preferences", None) if addon else None
    if prefs is None:
        return None
    if not prefs.use_cache:
        import tempfile
        return tempfile.mkdtemp(prefix="nrp-nocache-")
    return bpy.path.abspath(prefs.cache_dir) if prefs.cache_dir else None


CLASSES = (NRPPreferences,)


def register() -> None:
    for c in CLASSES:
        bpy.utils.register_class(c)


def unregister() -> None:
    for c in reversed(CLASSES):
        bpy.utils.unregister_class(c)

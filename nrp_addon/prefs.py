"""Add-on preferences: where nrp_core keeps its cache (eigenbases, descriptors), its size
limit, and a button that shows its size and clears it."""

import bpy
from bpy.props import BoolProperty, IntProperty, StringProperty

from nrp_core.cache import cache_usage, clear_cache

from .tasks.core_call import CacheChoice

ADDON_PACKAGE = __package__  # "nrp_addon" from a checkout, "bl_ext.<repo>.nrp" when installed

#: default size limit of the cache, MiB
DEFAULT_LIMIT_MB = 1024


def default_cache_folder() -> str | None:
    """The extension's own user folder ``<extensions>/.user/<repo>/nrp/cache`` when installed
    as an extension, else None (nrp_core's default: ``$NRP_CACHE_DIR`` or the user cache)."""
    try:
        return bpy.utils.extension_path_user(ADDON_PACKAGE, path="cache", create=True)
    except (ValueError, AttributeError, OSError):  # not an extension (a checkout), or Blender < 4.2
        return None


class NRPPreferences(bpy.types.AddonPreferences):
    bl_idname = ADDON_PACKAGE

    cache_dir: StringProperty(
        name="Cache directory",
        subtype="DIR_PATH",
        default="",
        description="Where eigenbases and descriptors are cached (empty: the extension's own user folder)",
    )
    use_cache: BoolProperty(
        name="Use cache", default=True, description="Reuse eigenbases and descriptors of meshes seen before"
    )
    use_process: BoolProperty(
        name="Compute in a separate process",
        default=True,
        description="Run Match, Find Parts and Solve Puzzle in a worker process, so Blender never stalls "
        "and Esc stops them at once (off: a worker thread)",
    )
    cache_limit_mb: IntProperty(
        name="Size limit (MiB)",
        default=DEFAULT_LIMIT_MB,
        min=16,
        soft_max=16384,
        description="Largest size of the cache; the least recently used entries are removed beyond it",
    )

    def draw(self, context):
        layout = self.layout
        layout.prop(self, "use_process")
        layout.prop(self, "use_cache")
        col = layout.column()
        col.enabled = self.use_cache
        col.prop(self, "cache_dir")
        col.prop(self, "cache_limit_mb")
        folder = cache_folder(self)
        used, entries = cache_usage(folder)
        row = col.row()
        row.label(
            text=f"{used / 2**20:.1f} MiB in {entries} entries" + (f" ({folder})" if folder else ""), icon="FILE_CACHE"
        )
        row.operator("nrp.clear_cache", icon="TRASH")


def _prefs(context):
    addon = context.preferences.addons.get(ADDON_PACKAGE)
    return getattr(addon, "preferences", None) if addon else None


def cache_folder(p) -> str | None:
    """The folder the preferences ``p`` name (None: nrp_core's default)."""
    return bpy.path.abspath(p.cache_dir) if p.cache_dir else default_cache_folder()


def use_process(context) -> bool:
    """Whether long jobs run in a worker process (the preference; True without preferences)."""
    p = _prefs(context)
    return True if p is None else bool(p.use_process)


def cache_dir(context) -> CacheChoice | None:
    """The cache to give nrp_core for this run (its folder and size limit), or None for its default.

    With caching switched off, a fresh temporary directory per run is used, so
    nothing from earlier runs is read.
    """
    p = _prefs(context)
    if p is None:
        return None
    if not p.use_cache:
        import tempfile

        return CacheChoice(tempfile.mkdtemp(prefix="nrp-nocache-"))
    return CacheChoice(cache_folder(p), int(p.cache_limit_mb) * 2**20)


class NRP_OT_clear_cache(bpy.types.Operator):
    """Remove every cached eigenbasis and descriptor (they are recomputed when needed)"""

    bl_idname = "nrp.clear_cache"
    bl_label = "Clear Cache"
    bl_options = {"INTERNAL"}

    def execute(self, context):
        p = _prefs(context)
        folder = cache_folder(p) if p is not None else None
        freed = clear_cache(folder)
        self.report({"INFO"}, f"NRP cache cleared: {freed / 2**20:.1f} MiB freed")
        return {"FINISHED"}


CLASSES = (NRPPreferences, NRP_OT_clear_cache)


def register() -> None:
    for c in CLASSES:
        bpy.utils.register_class(c)


def unregister() -> None:
    for c in reversed(CLASSES):
        bpy.utils.unregister_class(c)

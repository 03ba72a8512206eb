"""nrp Blender extension: dense correspondences between non-rigid, partial meshes.

Installed from a zip it is the module ``bl_ext.<repo>.nrp`` (manifest id ``nrp``);
from a checkout, ``import nrp_addon; nrp_addon.register()`` gives the same
operators (``bpy.ops.nrp.match``, ``find_parts``, ``solve_puzzle``, ``transfer``,
``clear``, ``show_colors``, ``color_material``), the "NRP" sidebar tab and the
Object > NRP menu. All geometry work is done by ``nrp_core`` (bundled as a wheel).

The bpy-free helpers (:mod:`.jobs`, :mod:`.colors`) import without Blender; the
Blender modules are imported by :func:`register`.
"""

from __future__ import annotations

import importlib

_MODULES = ("props", "prefs", "ops", "panel")


def _modules():
    return [importlib.import_module(f"{__name__}.{m}") for m in _MODULES]


def register() -> None:
    for m in _modules():
        m.register()


def unregister() -> None:
    for m in reversed(_modules()):
        m.unregister()

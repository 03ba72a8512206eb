"""nrp Blender extension: dense correspondences between non-rigid, partial meshes.

Installed from a zip it is the module ``bl_ext.<repo>.nrp`` (manifest id ``nrp``);
from a checkout, ``import nrp_addon; nrp_addon.register()`` gives the same
operators (``bpy.ops.nrp.match``, ``find_parts``, ``solve_puzzle``, ``transfer``,
``clear``, ``show_colors``, ``color_material``), the "NRP" sidebar tab and the
Object > NRP menu. All geometry work is done by ``nrp_core`` (bundled as a wheel).

The bpy-free helpers (:mod:`.jobs`, :mod:`.colors`, :mod:`.tasks.base`,
:mod:`.tasks.core_call`) import without Blender; the Blender modules are imported by
:func:`register`. What each operator computes lives in :mod:`.tasks`, one module per job. :mod:`.headless` (scripts) is an
attribute of the package, imported on first use: ``nrp_addon.headless.match_blend(...)``
works after a plain ``import nrp_addon``, and likewise for the installed
``bl_ext.user_default.nrp``.
"""

from __future__ import annotations

import importlib

_MODULES = ("props", "prefs", "ops", "panel")
#: Submodules reachable as attributes without an explicit import (loaded on first use).
_LAZY = ("headless",)


def __getattr__(name: str):
    if name in _LAZY:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _modules():
    return [importlib.import_module(f"{__name__}.{m}") for m in _MODULES]


def register() -> None:
    for m in _modules():
        m.register()


def unregister() -> None:
    for m in reversed(_modules()):
        m.unregister()

"""nrp Blender extension: dense correspondences between non-rigid, partial meshes.

Installed from a zip it is the module ``bl_ext.<repo>.nrp`` (manifest id ``nrp``);
from a checkout, ``import nrp_addon; nrp_addon.register()`` gives the same
operators (``bpy.ops.nrp.match``, ``find_parts``, ``solve_puzzle``, ``transfer``,
``clear``, ``show_colors``, ``color_material``), the "NRP" sidebar tab and the
Object > NRP menu. All geometry work is done by ``nrp_core`` (bundled as a wheel).
"""

from __future__ import annotations

from . import ops, panel, prefs, props

_MODULES = (props, prefs, ops, panel)


def register() -> None:
    for m in _MODULES:
        m.register()


def unregister() -> None:
    for m in reversed(_MODULES):
        m.unregister()

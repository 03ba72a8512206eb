"""Transfer of per-vertex data and edits between matched shapes, with surface-point precision."""

from nrp_core.transfer.fields import internal_map, surface_points_for, transfer_field
from nrp_core.transfer.parts import transfer_to_parts
from nrp_core.transfer.surface_points import SurfacePoints, refine_to_surface_points

__all__ = [
    "transfer_field",
    "transfer_to_parts",
    "surface_points_for",
    "internal_map",
    "SurfacePoints",
    "refine_to_surface_points",
]

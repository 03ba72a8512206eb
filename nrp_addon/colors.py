"""The add-on's colours: those of :mod:`nrp_core.palette` (one palette for Blender and the
core, so the colours can be computed in the worker process and the CLI's pictures match)."""

from nrp_core.palette import (  # noqa: F401
    DEFAULT_REGIONS,
    PALETTE_SRGB,
    UNMATCHED,
    coordinate_colors,
    label_colors,
    pull_colors,
    region_colors,
    region_labels,
    srgb_to_linear,
)

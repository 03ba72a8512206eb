"""Functional maps: energies and solvers, conversions, ZoomOut, ICP, partial maps."""

from nrp_core.fmaps.conversions import fm_to_p2p, p2p_to_fm
from nrp_core.fmaps.energies import orientation_operator, solve_fm
from nrp_core.fmaps.zoomout import zoomout
from nrp_core.geodesics.fps import farthest_point_samples

__all__ = ["fm_to_p2p", "p2p_to_fm", "solve_fm", "orientation_operator", "zoomout", "farthest_point_samples"]

"""Geodesic distances on meshes: heat method, exact (small meshes), FPS, local discs."""

from nrp_core.geodesics.discs import GeodesicDiscs, geodesic_discs
from nrp_core.geodesics.exact import exact_geodesic
from nrp_core.geodesics.fps import farthest_point_sampling
from nrp_core.geodesics.graph import edge_graph
from nrp_core.geodesics.heat import HeatGeodesics, heat_geodesics, mean_edge_length

__all__ = [
    "HeatGeodesics",
    "heat_geodesics",
    "mean_edge_length",
    "exact_geodesic",
    "farthest_point_sampling",
    "edge_graph",
    "GeodesicDiscs",
    "geodesic_discs",
]

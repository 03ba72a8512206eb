"""Geodesic distances on meshes."""

from nrp_core.geodesics.heat import HeatGeodesics, heat_geodesics

__all__ = ["HeatGeodesics", "heat_geodesics"]

"""Heat-method geodesic distances (libigl), from one or many sources."""

from __future__ import annotations

import numpy as np

from nrp_core.mesh.shape import Shape


class HeatGeodesics:
    """Precomputed heat-method solver for one shape; distances in model units."""

    def __init__(self, shape: Shape, t: float | None = None):
        import igl

        shape.require_faces("geodesic distances")
        self.shape = shape
        h2 = float(np.mean(np.sum((shape.vertices[shape.edges[:, 0]] - shape.vertices[shape.edges[:, 1]]) ** 2, axis=1)))
        self._t = h2 if t is None else t
        self._data = igl.HeatGeodesicsData()
        igl.heat_geodesics_precompute(shape.vertices, shape.faces, self._t, self._data)

    def distances(self, sources: np.ndarray | int) -> np.ndarray:
        """``(n,) float64`` distance from the nearest of ``sources`` (internal vertex ids)."""
        import igl

        src = np.atleast_1d(np.asarray(sources, dtype=np.int64))
        return np.asarray(igl.heat_geodesics_solve(self._data, src), dtype=np.float64).ravel()


def heat_geodesics(shape: Shape) -> HeatGeodesics:
    """The shape's memoised :class:`HeatGeodesics` solver."""
    if "heat_geodesics" not in shape._memo:
        shape._memo["heat_geodesics"] = HeatGeodesics(shape)
    return shape._memo["heat_geodesics"]

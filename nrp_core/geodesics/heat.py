"""Heat-method geodesic distances (libigl, Crane et al. 2013), from one or many sources.

Time step
---------
``t = t_factor * h**2`` with ``h`` the mean edge length (model units), so ``t`` is in
model units squared and scales with the mesh. ``t_factor = 1`` (the default) is the
value of Crane et al. and libigl. On smooth, regular meshes a larger factor is a little more
accurate; on curved, detailed surfaces a *smaller* factor is (larger ``t`` smooths the
distance across bumps). Most of the error is a constant under-estimate of a fraction of
``h`` that comes from the source's 1-ring (``tests/test_geodesics.py`` checks the accuracy).

``calibrate=True`` removes that constant offset: it shifts each source's field so that
its 1-ring neighbours get their Euclidean edge lengths on average. It only helps on smooth,
regular meshes, so it is off by default.

Precomputation (two sparse Cholesky factorisations) happens once per solver and is
reused by every call; :func:`heat_geodesics` memoises one solver per shape and
parameters in ``shape._memo``.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from nrp_core.errors import NRPInputError
from nrp_core.mesh.shape import Shape


def mean_edge_length(shape: Shape) -> float:
    """Mean length of the shape's unique edges (model units)."""
    e = shape.edges
    if e.shape[0] == 0:
        raise NRPInputError(f"'{shape.name}' has no edges. Fix: pass a triangle mesh with at least one face.")
    v = shape.vertices
    return float(np.mean(np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)))


def check_sources(shape: Shape, sources: object, what: str = "sources") -> np.ndarray:
    """Validate vertex ids: returns ``(k,) int64`` (k >= 1), internal ids in ``[0, n)``."""
    try:
        src = np.atleast_1d(np.asarray(sources)).ravel()
    except Exception as exc:  # pragma: no cover - exotic input
        raise NRPInputError(f"{what} must be vertex indices ({exc}). Fix: pass integers.") from exc
    if src.size == 0:
        raise NRPInputError(f"no {what} given. Fix: pass at least one vertex index.")
    if src.dtype.kind not in "iu":
        if src.dtype.kind == "f" and np.all(np.isfinite(src)) and np.all(src == np.round(src)):
            src = src.astype(np.int64)
        else:
            raise NRPInputError(
                f"{what} must be integer vertex indices, got dtype {src.dtype}. "
                "Fix: pass integer (internal) vertex ids."
            )
    src = src.astype(np.int64)
    bad = (src < 0) | (src >= shape.n_vertices)
    if np.any(bad):
        raise NRPInputError(
            f"{what} contain vertex ids outside [0, {shape.n_vertices}) for '{shape.name}' "
            f"(e.g. {int(src[bad][0])}). Fix: pass internal vertex ids of this shape "
            "(convert user ids with shape.original_to_internal_indices)."
        )
    return src


class HeatGeodesics:
    """Precomputed heat-method solver for one shape; distances in model units.

    Parameters
    ----------
    shape : a triangle-mesh :class:`Shape`.
    t : heat time step (model units squared); overrides ``t_factor`` when given.
    t_factor : ``t = t_factor * mean_edge_length**2`` (default 1, see module doc).
    calibrate : shift each field so the source's 1-ring gets its Euclidean edge lengths.
    """

    def __init__(self, shape: Shape, t: float | None = None, *, t_factor: float = 1.0, calibrate: bool = False):
        import igl

        shape.require_faces("geodesic distances")
        if t is None:
            if not (np.isfinite(t_factor) and t_factor > 0):
                raise NRPInputError(f"t_factor must be a positive number, got {t_factor}. Fix: use e.g. 1.0.")
            t = float(t_factor) * mean_edge_length(shape) ** 2
        elif not (np.isfinite(t) and t > 0):
            raise NRPInputError(f"heat time step t must be positive, got {t}. Fix: leave t=None for the default.")
        self.shape = shape
        self.calibrate = bool(calibrate)
        self._t = float(t)
        self._data = self._precompute(igl, shape, self._t)
        self._labels = shape.component_labels if shape.n_components > 1 else None
        self._adj = None

    @staticmethod
    def _precompute(igl, shape: Shape, t: float):
        # The cotangent factorisation can fail on meshes with many (near-)right or obtuse
        # angles (e.g. bent grids); the intrinsic-Delaunay Laplacian is then well posed.
        for intrinsic in (False, True):
            data = igl.HeatGeodesicsData()
            data.use_intrinsic_delaunay = intrinsic
            try:
                igl.heat_geodesics_precompute(shape.vertices, shape.faces, t, data)
                return data
            except RuntimeError:
                continue
        raise NRPInputError(
            f"the heat-method factorisation failed on '{shape.name}' (even with an intrinsic "
            "Delaunay Laplacian). Fix: repair the mesh (remove degenerate/needle triangles, "
            "e.g. Blender 'Merge by Distance' + 'Triangulate', or remesh) and retry."
        )

    @property
    def t(self) -> float:
        """The heat time step in model units squared."""
        return self._t

    # ------------------------------------------------------------------ internals
    def _adjacency(self):
        if self._adj is None:
            e = self.shape.edges
            n = self.shape.n_vertices
            a = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
            self._adj = (a + a.T).tocsr()
        return self._adj

    def _solve(self, src: np.ndarray) -> np.ndarray:
        import igl

        d = np.asarray(igl.heat_geodesics_solve(self._data, src), dtype=np.float64).ravel()
        if self.calibrate:
            adj = self._adjacency()
            nb = np.unique(adj[src].indices)
            nb = nb[~np.isin(nb, src)]
            if nb.size:
                v = self.shape.vertices
                ref = cKDTree(v[src]).query(v[nb])[0]  # Euclidean distance to nearest source
                d = d + float(np.mean(ref - d[nb]))
                d[src] = 0.0
        if self._labels is not None:
            # the heat method is undefined across components: unreachable = inf
            reach = np.isin(self._labels, np.unique(self._labels[src]))
            d[~reach] = np.inf
        np.maximum(d, 0.0, out=d)
        return d

    # ------------------------------------------------------------------ public
    def distances(self, sources: np.ndarray | int) -> np.ndarray:
        """``(n,) float64``: distance from the nearest of ``sources`` (internal vertex ids).

        Vertices on other connected components than every source get ``inf``.
        """
        return self._solve(check_sources(self.shape, sources))

    def distances_many(self, sources: np.ndarray, dtype: type = np.float32) -> np.ndarray:
        """``(k, n)`` array: row ``i`` is the distance field of ``sources[i]`` alone.

        Memory: ``k * n * itemsize`` bytes (float32: 4 bytes, e.g. 100 sources at 100k
        vertices = 40 MB); rows are filled in place, no (k, n) float64 temporary.
        libigl solves one right-hand side per call (a back-substitution pair reusing the
        precomputed factorisation), so the cost is ``k`` per-source solves.
        """
        src = check_sources(self.shape, sources)
        out = np.empty((src.size, self.shape.n_vertices), dtype=dtype)
        for i, s in enumerate(src):  # one factorised solve per source (C++), no per-vertex loop
            out[i] = self._solve(np.array([s], dtype=np.int64))
        return out


def heat_geodesics(shape: Shape, *, t_factor: float = 1.0, calibrate: bool = False) -> HeatGeodesics:
    """The shape's memoised :class:`HeatGeodesics` solver for these parameters."""
    key = "heat_geodesics" if (t_factor == 1.0 and not calibrate) else f"heat_geodesics:{t_factor!r}:{calibrate}"
    if key not in shape._memo:
        shape._memo[key] = HeatGeodesics(shape, t_factor=t_factor, calibrate=calibrate)
    return shape._memo[key]

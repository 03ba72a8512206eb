"""Sample meshes that know where each vertex sits on the rest surface; pieces; ground truth.

Ground truth by construction. Every vertex of every sample mesh carries its *rest
position* ``rest (n, 3)``: a point of the body's implicit rest surface (NaN for the
unrelated extra piece). A full pose is a fresh mesh of the rest surface moved by
skinning; a piece is a subset of such a mesh (``parent`` + ``keep`` mask) whose
positions may be perturbed (noise moves ``vertices``, never ``rest``).

The ground truth from mesh A to mesh B maps vertex ``a`` to the vertex of B whose
rest position is nearest to ``rest_A[a]``, and to -1 when that rest point is not part
of B: B's membership of a rest point is the ``keep`` flag of the nearest vertex of B's
parent (a full mesh), so cuts, holes and dropped fragments of B are honoured exactly up
to one vertex spacing. For repeated parts the rest point is first carried rigidly to
the other instance (see :class:`sample_scenes.creatures.Body`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from sample_scenes.remesh import largest_component_mask, vertex_normals


@dataclass(eq=False)
class SampleMesh:
    """One mesh of the sample set. ``vertices`` posed ``(n, 3) float64``, ``faces``
    ``(m, 3) int64``, ``rest`` ``(n, 3) float64`` rest-surface points (NaN: no body),
    ``parent`` the full mesh it was cut from (None for full meshes) and ``keep``
    ``(n_parent,) bool`` the parent vertices it kept."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    rest: np.ndarray
    body: str
    parent: "SampleMesh | None" = None
    keep: np.ndarray | None = None

    @property
    def n_vertices(self) -> int:
        return int(len(self.vertices))

    def mean_edge(self, rest: bool = False) -> float:
        v = self.rest if rest else self.vertices
        f = self.faces
        e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
        return float(np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1).mean())

    def tree(self) -> cKDTree:
        if not hasattr(self, "_tree"):
            self._tree = cKDTree(self.rest)
        return self._tree

    def contains(self, rest_points: np.ndarray) -> np.ndarray:
        """``(k,) bool``: whether each rest point lies on the part of the body this mesh covers."""
        ok = np.isfinite(rest_points).all(axis=1)
        out = np.zeros(len(rest_points), dtype=bool)
        if not np.isfinite(self.rest).all() or not ok.any():
            return out
        if self.parent is None:
            out[ok] = True
            return out
        _, idx = self.parent.tree().query(rest_points[ok])
        out[ok] = self.keep[idx]
        return out


def ground_truth(a: SampleMesh, b: SampleMesh, transform=None) -> np.ndarray:
    """``(n_a,) int64``: vertex of ``b`` for each vertex of ``a``, -1 where none.

    ``transform``: optional function carrying rest points ``(k, 3)`` of ``a`` to the
    rest points they correspond to on ``b`` (a repeated part's rigid motion).
    """
    out = np.full(a.n_vertices, -1, dtype=np.int64)
    if a.body != b.body or not np.isfinite(b.rest).all():
        return out
    p = a.rest if transform is None else transform(a.rest)
    ok = np.isfinite(p).all(axis=1)
    if not ok.any():
        return out
    dist, idx = b.tree().query(p[ok])
    tol = 2.0 * b.mean_edge(rest=True)
    valid = b.contains(p[ok]) & (dist <= tol)
    sel = np.flatnonzero(ok)
    out[sel[valid]] = idx[valid]
    return out


def extract(parent: SampleMesh, keep: np.ndarray, name: str, largest_only: bool = True) -> SampleMesh:
    """The piece of ``parent`` on the vertices ``keep`` (faces with all corners kept;
    the largest component only, unless ``largest_only`` is False), in the parent's
    vertex order."""
    keep = np.asarray(keep, dtype=bool)
    f = parent.faces[keep[parent.faces].all(axis=1)]
    if largest_only:
        comp = largest_component_mask(parent.n_vertices, f)
    else:
        comp = np.zeros(parent.n_vertices, dtype=bool)
        comp[f.ravel()] = True
    f = f[comp[f[:, 0]]]
    new = np.cumsum(comp) - 1
    return SampleMesh(name, parent.vertices[comp], new[f], parent.rest[comp], parent.body, parent, comp)


def plane_cut(mesh: SampleMesh, rng: np.random.Generator, keep_fraction: float, name: str) -> SampleMesh:
    """Cut by a random plane in posed space, keeping about ``keep_fraction`` of the vertices."""
    n = rng.standard_normal(3)
    n /= np.linalg.norm(n)
    proj = mesh.vertices @ n
    return extract(mesh, proj >= np.quantile(proj, 1.0 - keep_fraction), name)


def holes(
    mesh: SampleMesh, rng: np.random.Generator, centers_from: np.ndarray, count: int, radius: float, name: str
) -> SampleMesh:
    """Remove ``count`` geodesic discs of ``radius`` (model units) centred at vertices drawn from ``centers_from``."""
    from nrp_core.geodesics import heat_geodesics
    from nrp_core.mesh import make_shape

    shape = make_shape(mesh.vertices, mesh.faces, name=mesh.name)
    if shape.n_vertices != mesh.n_vertices or shape.warnings:
        raise ValueError(f"{mesh.name}: expected a clean mesh, make_shape repaired it: {shape.warnings}")
    solver = heat_geodesics(shape)
    keep = np.ones(mesh.n_vertices, dtype=bool)
    pool = np.array(centers_from, dtype=np.int64)
    for _ in range(count):
        c = int(pool[rng.integers(len(pool))])
        dist = solver.distances(np.array([c]))
        keep &= dist > radius
        far = dist[pool] > 2.5 * radius  # next centre away from this hole
        if far.any():
            pool = pool[far]
    return extract(mesh, keep, name)


def with_noise(piece: SampleMesh, rng: np.random.Generator, sigma: float, name: str) -> SampleMesh:
    """A copy of ``piece`` with Gaussian noise of ``sigma`` (model units) along vertex normals."""
    n = vertex_normals(piece.vertices, piece.faces)
    v = piece.vertices + sigma * rng.standard_normal(piece.n_vertices)[:, None] * n
    return SampleMesh(name, v, piece.faces, piece.rest, piece.body, piece.parent, piece.keep)

"""Midpoint subdivision (nrp_core.mesh.subdivide): libigl's upsample on manifold meshes, and
no adjacency assumptions on meshes that are not."""

from __future__ import annotations

import numpy as np
import trimesh

from nrp_core.mesh.subdivide import subdivided


def _signed_volume(V, F):
    return float(np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6)


def test_same_vertices_as_libigl_upsample_and_orientation_kept():
    import igl

    m = trimesh.creation.icosphere(2)
    V, F = np.asarray(m.vertices), np.asarray(m.faces, dtype=np.int64)
    U, G = subdivided(V, F, 2)
    U2, _ = igl.upsample(V, F, 2)
    assert G.shape == (16 * len(F), 3) and np.array_equal(U[: len(V)], V)
    assert np.array_equal(np.unique(np.round(U, 12), axis=0), np.unique(np.round(U2, 12), axis=0))
    sub = trimesh.Trimesh(U, G, process=False)
    assert sub.is_watertight and sub.is_winding_consistent
    assert np.isclose(sub.area, m.area) and np.isclose(_signed_volume(U, G), _signed_volume(V, F))


def test_an_edge_of_three_faces_is_split_once():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], dtype=float)
    F = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])  # edge 0-1 shared by three faces
    U, G = subdivided(V, F, 1)
    assert len(U) == 5 + 7  # 7 distinct edges, one midpoint each
    assert np.sum(np.all(np.isclose(U, [0.5, 0, 0]), axis=1)) == 1
    assert len(G) == 12 and np.isclose(trimesh.Trimesh(U, G, process=False).area, trimesh.Trimesh(V, F).area)

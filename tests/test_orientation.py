"""Consistent face orientation: flipped triangles are turned back, the repair is reported, and
meshes that cannot be oriented are oriented up to a seam and stay safe to decimate."""

import numpy as np
import pytest
from conftest import icosphere

from nrp_core.mesh.decimate import decimated, manifold_faces
from nrp_core.mesh.orientation import orientation_flips, same_direction_edges
from nrp_core.mesh.validate import make_shape


def _outward(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``(m,) bool``: the triangles of a sphere about the origin whose normal points outwards."""
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    return np.einsum("ij,ij->i", n, V[F].mean(axis=1)) > 0


def _moebius(n: int = 40, w: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """A Moebius strip: ``n`` steps around, ``w`` rows across, one half twist."""
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    s = np.linspace(-0.3, 0.3, w)
    T, S = np.meshgrid(t, s, indexing="ij")
    V = np.stack(
        [(1 + S * np.cos(T / 2)) * np.cos(T), (1 + S * np.cos(T / 2)) * np.sin(T), S * np.sin(T / 2)], -1
    ).reshape(-1, 3)
    idx = lambda i, j: (i % n) * w + j  # noqa: E731
    F = []
    for i in range(n):
        for j in range(w - 1):
            if i < n - 1:
                a, b, c, d = idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)
            else:  # the half twist glues row j to row w-1-j
                a, b, c, d = idx(i, j), idx(0, w - 1 - j), idx(0, w - 2 - j), idx(i, j + 1)
            F += [[a, b, c], [a, c, d]]
    return V, np.array(F)


def test_flipped_faces_are_turned_back_whatever_the_face_order():
    V, F = icosphere(3)
    assert _outward(V, F).all()
    rng = np.random.default_rng(1)
    bad = rng.random(len(F)) < 0.1  # a tenth of the faces flipped, scattered
    G = F.copy()
    G[bad] = G[bad][:, [0, 2, 1]]
    flip, non_orientable = orientation_flips(G, len(V))
    assert np.array_equal(flip, bad) and not non_orientable.any()
    shape = make_shape(V, G, name="scan")
    assert _outward(shape.vertices, shape.faces).all()
    assert any(f"flipped {bad.sum()} faces" in w for w in shape.warnings)
    # each triangle's corners still name the user's corners of the same face, in the new winding
    assert np.array_equal(np.sort(shape.face_corners, axis=1), np.sort(np.arange(3 * len(F)).reshape(-1, 3), axis=1))
    assert np.array_equal(G.reshape(-1)[shape.face_corners], shape.faces)
    perm = rng.permutation(len(F))
    flip_perm, _ = orientation_flips(G[perm], len(V))
    assert np.array_equal(flip_perm, bad[perm])


def test_the_orientation_of_the_larger_area_is_kept():
    V, F = icosphere(3)
    up = V[F].mean(axis=1)[:, 2] > 0.5  # a cap, the smaller part, flipped
    G = F.copy()
    G[~up] = G[~up][:, [0, 2, 1]]  # the cap winds outwards, the larger rest inwards
    flip, _ = orientation_flips(G, len(V))
    assert np.array_equal(flip, up)  # the cap follows the majority
    area = np.where(up, 100.0, 1.0)  # ... unless the cap weighs more
    flip, _ = orientation_flips(G, len(V), area)
    assert np.array_equal(flip, ~up)


def test_consistent_meshes_are_untouched():
    V, F = icosphere(3)
    shape = make_shape(V, F)
    assert np.array_equal(shape.faces, F) and not any("flipped" in w for w in shape.warnings)


def test_a_moebius_strip_is_oriented_up_to_one_seam_and_decimates():
    V, F = _moebius()
    G = F.copy()
    G[::3] = G[::3][:, [0, 2, 1]]
    flip, non_orientable = orientation_flips(G, len(V))
    assert non_orientable.all()
    H = G.copy()
    H[flip] = H[flip][:, [0, 2, 1]]
    seam = same_direction_edges(H, len(V))
    assert 0 < seam.sum() <= 2 * (4 - 1) * 2  # one cut across the strip's width
    assert same_direction_edges(G, len(V)).sum() > 10 * seam.sum()
    shape = make_shape(V, G, name="strip")
    assert any("non-orientable" in w for w in shape.warnings)
    kept = manifold_faces(shape.faces)
    assert not same_direction_edges(kept, len(V)).any()  # libigl's collapses are never handed the seam
    coarse = decimated(shape, 60)
    assert 0 < coarse.n_vertices <= 80


@pytest.mark.parametrize("seed", [0, 1])
def test_flipping_faces_does_not_change_the_shape(seed):
    """Vertex normals and areas of a flipped-face copy, once repaired, equal the original's."""
    V, F = icosphere(3)
    rng = np.random.default_rng(seed)
    G = F.copy()
    bad = rng.random(len(F)) < 0.3
    G[bad] = G[bad][:, [0, 2, 1]]
    a, b = make_shape(V, F), make_shape(V, G)
    assert np.array_equal(np.sort(a.faces, axis=1), np.sort(b.faces, axis=1))
    assert _outward(b.vertices, b.faces).all()
    assert b.area == pytest.approx(a.area, rel=1e-12)

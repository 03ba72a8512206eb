"""Gaussian and mean curvature: analytic values on spheres and cylinders, invariances, errors."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import icosphere

from nrp_core.descriptors import curvature, gaussian_curvature, mean_curvature
from nrp_core.errors import NRPInputError
from nrp_core.mesh import make_shape


@pytest.mark.parametrize("r", [0.3, 2.5])
def test_sphere_radius_r(sphere2k, r):
    V, F = sphere2k
    shape = make_shape(r * V, F)
    K = gaussian_curvature(shape, scale_free=False)
    H = mean_curvature(shape, scale_free=False)
    assert np.abs(K * r**2 - 1).max() < 0.03  # K = 1 / r^2
    assert np.abs(H * r - 1).max() < 0.03  # H = 1 / r, positive with outward winding
    # scale-free: the unit-area sphere's values, 4 pi and 2 sqrt(pi)
    c = curvature(shape)
    assert c.shape == (shape.n_vertices, 2) and c.dtype == np.float64
    assert np.abs(c[:, 0] / (4 * np.pi) - 1).max() < 0.03
    assert np.abs(c[:, 1] / (2 * np.sqrt(np.pi)) - 1).max() < 0.03
    # Gauss-Bonnet holds exactly for the angle defect
    import igl

    mass = np.asarray(igl.massmatrix(shape.vertices, F, igl.MASSMATRIX_TYPE_VORONOI).diagonal())
    assert np.isclose(np.sum(K * mass), 4 * np.pi)


def test_inverted_winding_flips_mean_curvature_sign(sphere2k):
    V, F = sphere2k
    H = mean_curvature(make_shape(V, F[:, ::-1]), scale_free=False)
    assert np.all(H < 0)


def test_open_cylinder_interior_and_boundary():
    r, nu, nv = 0.5, 64, 40
    u = np.arange(nu) / nu * 2 * np.pi
    z = np.linspace(0, 3.0, nv)
    U, Z = np.meshgrid(u, z, indexing="ij")
    V = np.stack([r * np.cos(U).ravel(), r * np.sin(U).ravel(), Z.ravel()], 1)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv - 1), indexing="ij")
    a, b, c, d = i * nv + j, ((i + 1) % nu) * nv + j, ((i + 1) % nu) * nv + j + 1, i * nv + j + 1
    F = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    shape = make_shape(V, F)
    K = gaussian_curvature(shape, scale_free=False)
    H = mean_curvature(shape, scale_free=False)
    interior = (Z.ravel() > 0) & (Z.ravel() < 3.0)
    assert np.abs(K[interior]).max() < 1e-8  # developable: K = 0
    assert np.abs(H * 2 * r - 1).max() < 0.03  # H = 1 / (2 r), boundary rows too (neighbour mean)


def test_invariant_under_rigid_motion_and_scaling(sphere2k):
    V, F = sphere2k
    V = V * (1 + 0.2 * V[:, [0]] ** 2)  # an ellipsoid-like bump: non-constant curvature
    q, _ = np.linalg.qr(np.random.default_rng(1).standard_normal((3, 3)))
    q *= np.sign(np.linalg.det(q))
    a = curvature(make_shape(V, F))
    b = curvature(make_shape(4.2 * V @ q.T + [1.0, 2.0, -3.0], F))
    np.testing.assert_allclose(b, a, rtol=1e-8, atol=1e-10 * np.abs(a).max())
    assert np.ptp(a[:, 0]) > 0.5  # the test is not trivial
    assert curvature(make_shape(V, F), "gaussian").shape == (len(V), 1)
    assert curvature(make_shape(V, F), "mean").shape == (len(V), 1)


def test_point_cloud_and_bad_kind(sphere2k):
    V, F = sphere2k
    with pytest.raises(NRPInputError, match="point cloud"):
        curvature(make_shape(V, None))
    with pytest.raises(NRPInputError, match="kind"):
        curvature(make_shape(V, F), "ricci")


def test_icosphere_fine_mesh_accuracy():
    V, F = icosphere(3)  # coarse: 642 vertices, still within 5 %
    shape = make_shape(V, F)
    assert np.abs(gaussian_curvature(shape, scale_free=False) - 1).max() < 0.05
    assert np.abs(mean_curvature(shape, scale_free=False) - 1).max() < 0.05

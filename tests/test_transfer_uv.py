"""UV transfer across seams and texture baking."""

from __future__ import annotations

import numpy as np
import pytest

from nrp_core.mesh import make_shape
from nrp_core.transfer import surface_points_for
from nrp_core.transfer.texture import bake_texture, rasterize_uv, sample_bilinear
from nrp_core.transfer.uv import transfer_uvs, uv_islands
from tests.conftest import icosphere


def _spherical_uv(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Per-corner ``(3m, 2)`` longitude/latitude UVs with a seam at longitude 180 deg."""
    p = v[f]  # (m, 3, 3)
    u = np.arctan2(p[..., 1], p[..., 0]) / (2 * np.pi) + 0.5
    w = np.arccos(np.clip(p[..., 2] / np.linalg.norm(p, axis=-1), -1, 1)) / np.pi
    wrap = (u.max(1) - u.min(1)) > 0.5
    u[wrap] = np.where(u[wrap] < 0.5, u[wrap] + 1.0, u[wrap])
    return np.stack([u, 1 - w], -1).reshape(-1, 2)


def _rot(seed):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def test_islands_split_at_uv_seams_only():
    f = np.array([[0, 1, 2], [0, 2, 3]])
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 0], [1, 1], [0, 1]], float).reshape(2, 3, 2)
    assert len(set(uv_islands(f, uv))) == 1
    uv2 = uv.copy()
    uv2[1] += 2.0  # same geometry, second triangle elsewhere on the sheet
    assert len(set(uv_islands(f, uv2))) == 2


def test_uv_transfer_identity_is_exact_including_seams():
    v, f = icosphere(3)
    s = make_shape(v, f)
    uv = _spherical_uv(v, f)
    out = transfer_uvs(np.arange(len(v)), s, s, uv)
    np.testing.assert_allclose(out, uv, atol=1e-9)


@pytest.mark.slow
def test_uv_transfer_across_triangulations_keeps_faces_on_one_side_of_the_seam():
    from scipy.spatial import cKDTree

    vs, fs = icosphere(3)
    vt, ft = icosphere(4)
    vt = vt @ _rot(3).T
    src, tgt = make_shape(vs, fs), make_shape(vt, ft)
    T = cKDTree(vs).query(vt)[1]
    uv_s = _spherical_uv(vs, fs)
    out = transfer_uvs(T, src, tgt, uv_s).reshape(-1, 3, 2)
    truth = _spherical_uv(vt, ft).reshape(-1, 3, 2)
    spread = out[..., 0].max(1) - out[..., 0].min(1)
    away_from_poles = np.abs(truth[..., 1] - 0.5).max(1) < 0.4
    assert spread[away_from_poles].max() < 0.1  # no face stretched across the sheet
    # naive interpolation (no chart choice) does straddle the seam: the test can fail
    pts = surface_points_for(T, src, tgt)
    naive = np.einsum("tcj,tcjd->tcd", pts.bary[ft], uv_s.reshape(-1, 3, 2)[pts.face[ft]])
    assert (naive[..., 0].max(1) - naive[..., 0].min(1))[away_from_poles].max() > 0.5
    err = np.abs(((out - truth)[..., 0] + 0.5) % 1.0 - 0.5)  # longitude error modulo the wrap
    assert np.median(err[away_from_poles]) < 0.01


def test_rasterize_and_bake_identity():
    h = w = 64
    yy, xx = np.mgrid[0:h, 0:w]
    image = np.stack([xx / w, yy / h, np.zeros_like(xx, float)], -1)
    tri_uv = np.array([[[0, 0], [1, 0], [1, 1]], [[0, 0], [1, 1], [0, 1]]], float)
    pix, tri, bary = rasterize_uv(tri_uv, (h, w))
    assert len(pix) == h * w  # two triangles cover the square, each texel once
    baked, cov = bake_texture(tri_uv, tri_uv, image, (h, w))
    assert cov.all()
    np.testing.assert_allclose(baked, image, atol=1e-9)
    centre = sample_bilinear(image, np.array([[0.5, 0.5]]))
    np.testing.assert_allclose(centre[0, :2], [0.5 - 0.5 / w, 0.5 - 0.5 / h], atol=1e-9)

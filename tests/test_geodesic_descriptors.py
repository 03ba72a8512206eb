"""The geodesic distance-distribution descriptor and the combined descriptor."""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import numpy as np
import pytest
from conftest import icosphere
from scipy.spatial.transform import Rotation

from nrp_core.descriptors.combined import BLOCKS, combined_descriptor, normalize_block
from nrp_core.descriptors.geodesic import geodesic_descriptor
from nrp_core.errors import NRPInputError
from nrp_core.mesh import make_shape


def bumpy_sphere(subdiv: int = 4, amp: float = 0.15):
    v, f = icosphere(subdiv)
    th, ph = np.arctan2(v[:, 1], v[:, 0]), np.arccos(np.clip(v[:, 2], -1, 1))
    return make_shape(v * (1 + amp * np.sin(5 * th) * np.sin(4 * ph))[:, None], f, "bumpy")


def strip(nx: int = 60, ny: int = 30, bend: float | None = None, stretch: float = 1.0):
    """A flat strip ~2 x 1, meshed by a non-uniform (so not mirror-symmetric) grid;
    ``bend`` rolls it onto a cylinder of that radius (an isometry), ``stretch`` scales x."""
    u, w = np.meshgrid(np.linspace(0, 2, nx), np.linspace(0, 1, ny), indexing="ij")
    u, w = u.ravel(), w.ravel()
    x = (u + 0.3 * u**2) / 2.2 * 2 * stretch
    y = w + 0.05 * np.sin(3 * u) * w * (1 - w)
    if bend:
        v = np.stack([bend * np.sin(x / bend), y, bend * (1 - np.cos(x / bend))], 1)
    else:
        v = np.stack([x, y, np.zeros_like(x)], 1)
    i, j = np.meshgrid(np.arange(nx - 1), np.arange(ny - 1), indexing="ij")
    a = (i * ny + j).ravel()
    f = np.concatenate([np.stack([a, a + ny, a + ny + 1], 1), np.stack([a, a + ny + 1, a + 1], 1)])
    return make_shape(v, f, "strip")


def rel_diff(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b, axis=1).mean() / np.linalg.norm(a, axis=1).mean())


@pytest.fixture(scope="module")
def bumpy2k():
    return bumpy_sphere(4)


def test_geodesic_descriptor_shape_and_order(bumpy2k):
    d = geodesic_descriptor(bumpy2k, n_landmarks=32, n_quantiles=8)
    assert d.shape == (bumpy2k.n_vertices, 9) and d.dtype == np.float64
    assert np.all(np.isfinite(d))
    assert np.all(np.diff(d[:, :8], axis=1) >= -1e-12)  # quantiles are non-decreasing
    assert np.all(d[:, 8] <= d[:, 7] + 1e-12) and np.all(d[:, 8] >= d[:, 0] - 1e-12)  # mean within
    # not constant: it separates vertices (bumps vs valleys)
    assert np.all(d.std(axis=0) > 1e-3)


def test_geodesic_descriptor_rigid_and_scale_invariant(bumpy2k):
    d = geodesic_descriptor(bumpy2k, n_landmarks=32)
    rot = Rotation.from_euler("xyz", [0.3, 1.1, -0.7]).as_matrix()
    moved = make_shape(2.5 * bumpy2k.vertices @ rot.T + [1.0, -2.0, 3.0], bumpy2k.faces)
    d2 = geodesic_descriptor(moved, n_landmarks=32)
    assert rel_diff(d, d2) < 1e-5


def test_geodesic_descriptor_near_isometry_invariant():
    """Rolling a flat strip onto a cylinder (an isometry) leaves the descriptor unchanged
    up to discretisation (measured 0.01 %); a non-isometric 1.6x stretch changes it by
    > 10 % (measured 22 %). (On a mirror-symmetric mesh FPS ties can flip the landmark
    set, which costs a few % instead: measured 1.1 % with 64 landmarks, 4.5 % with 32.)"""
    flat = geodesic_descriptor(strip(), n_landmarks=32)
    bent = geodesic_descriptor(strip(bend=0.7), n_landmarks=32)
    stretched = geodesic_descriptor(strip(stretch=1.6), n_landmarks=32)
    assert rel_diff(flat, bent) < 0.01
    assert rel_diff(flat, stretched) > 0.10


def test_geodesic_descriptor_bad_params(bumpy2k):
    with pytest.raises(NRPInputError, match="Fix"):
        geodesic_descriptor(bumpy2k, n_landmarks=1)
    with pytest.raises(NRPInputError, match="Fix"):
        geodesic_descriptor(bumpy2k, n_quantiles=0)


# ------------------------------------------------------------------ combined
def test_normalize_block_properties():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(500, 6)) * [1, 10, 100, 1e-3, 5, 0] + [0, 3, -7, 1, 2, 4]
    z = normalize_block(x, "zscore")
    np.testing.assert_allclose(z.mean(axis=0), 0, atol=1e-12)
    assert np.all(z[:, 5] == 0)  # constant column
    np.testing.assert_allclose(z[:, :5].std(axis=0), 1 / np.sqrt(5))
    assert np.sqrt(np.mean(np.sum(z**2, axis=1))) == pytest.approx(1.0)
    r = normalize_block(x, "rms")
    assert np.sqrt(np.mean(np.sum(r**2, axis=1))) == pytest.approx(1.0)
    np.testing.assert_allclose(r * np.sqrt(np.mean(np.sum(x**2, axis=1))), x)
    with pytest.raises(NRPInputError, match="normalisation"):
        normalize_block(x, "minmax")


def test_combined_blocks_weights_and_slices(bumpy2k):
    spec = {"geodesic": 2.0, "shot": 0.5}
    params = {"geodesic": {"n_landmarks": 24, "n_quantiles": 8}, "shot": {"radius": 0.1}}
    out = combined_descriptor(bumpy2k, spec, params)
    x, blocks = out
    assert list(blocks) == ["geodesic", "shot"]
    assert blocks["geodesic"] == slice(0, 9) and blocks["shot"].start == 9
    assert x.shape == (bumpy2k.n_vertices, blocks["shot"].stop) and x.dtype == np.float64
    for name, w in spec.items():
        b = x[:, blocks[name]]
        assert np.sqrt(np.mean(np.sum(b**2, axis=1))) == pytest.approx(w, rel=1e-9)
        np.testing.assert_allclose(b.mean(axis=0), 0, atol=1e-9)
    # the geodesic block is the normalised geodesic descriptor
    g = geodesic_descriptor(bumpy2k, 24, 8)
    np.testing.assert_allclose(x[:, blocks["geodesic"]], 2.0 * normalize_block(g))
    # zero weight skips a block
    only = combined_descriptor(bumpy2k, {"geodesic": 1.0, "shot": 0.0}, params)
    assert list(only.blocks) == ["geodesic"] and only.values.shape[1] == 9


SMALL = {"hks": {"k": 30, "n_times": 16}, "wks": {"k": 30, "n_energies": 16}, "curvature": {}}


@pytest.mark.parametrize("block", ["hks", "wks", "curvature"])
def test_combined_with_other_blocks_when_present(bumpy2k, block):
    if importlib.util.find_spec(BLOCKS[block][0]) is None:
        pytest.skip(f"{BLOCKS[block][0]} not written yet")
    x, blocks = combined_descriptor(
        bumpy2k, {block: 1.0, "geodesic": 1.0}, {block: SMALL[block], "geodesic": {"n_landmarks": 16}}
    )
    assert x.shape[0] == bumpy2k.n_vertices and list(blocks) == [block, "geodesic"]
    assert np.sqrt(np.mean(np.sum(x[:, blocks[block]] ** 2, axis=1))) == pytest.approx(1.0)


def test_combined_errors(bumpy2k, monkeypatch):
    with pytest.raises(NRPInputError, match="unknown descriptor block"):
        combined_descriptor(bumpy2k, {"sift": 1.0})
    with pytest.raises(NRPInputError, match=">= 0"):
        combined_descriptor(bumpy2k, {"geodesic": -1.0})
    with pytest.raises(NRPInputError, match="no block"):
        combined_descriptor(bumpy2k, {"geodesic": 0.0})
    with pytest.raises(NRPInputError, match="not in spec"):
        combined_descriptor(bumpy2k, {"geodesic": 1.0}, {"shot": {}})
    monkeypatch.setitem(BLOCKS, "future", ("nrp_core.descriptors._not_written_yet", ("f",)))
    with pytest.raises(NRPInputError, match="not available"):
        combined_descriptor(bumpy2k, {"future": 1.0})
    # a zero-weight block is not imported, so an unwritten module is harmless there
    assert combined_descriptor(bumpy2k, {"future": 0.0, "geodesic": 1.0}).values.shape[1] == 17


def test_geodesic_descriptor_disk_cache(bumpy2k, tmp_path):
    fresh = make_shape(bumpy2k.vertices, bumpy2k.faces)
    d1 = geodesic_descriptor(fresh, n_landmarks=16, cache=tmp_path)
    assert len(list(tmp_path.rglob("*.npz"))) == 1
    again = make_shape(bumpy2k.vertices, bumpy2k.faces)  # new object: no memo, cache hit
    np.testing.assert_array_equal(geodesic_descriptor(again, n_landmarks=16, cache=tmp_path), d1)
    for f in tmp_path.rglob("*.npz"):  # a corrupt entry is recomputed, not trusted
        f.write_bytes(b"garbage")
    third = make_shape(bumpy2k.vertices, bumpy2k.faces)
    np.testing.assert_allclose(geodesic_descriptor(third, n_landmarks=16, cache=tmp_path), d1)
    geodesic_descriptor(make_shape(bumpy2k.vertices, bumpy2k.faces), n_landmarks=16, cache=False)
    assert not list(Path(os.environ["NRP_CACHE_DIR"]).rglob("*.npz"))  # nothing written


@pytest.mark.data
@pytest.mark.slow
def test_geodesic_descriptor_on_faust_pair(data_dir):
    """Two poses of one FAUST_r person (independent remeshings): at ground-truth
    corresponding points the descriptors differ by ~3 % of their norm (measured 2.6 %),
    about 11x less than at random pairs (the descriptor is intrinsic, so it cannot tell
    left from right: it is meant to be combined with others, not matched alone)."""
    from nrp_core.mesh import load_shape

    root = data_dir / "faust_r_5k"
    out = []
    for name in ("tr_reg_000", "tr_reg_001"):
        s = load_shape(root / "off" / f"{name}.off")
        gt = s.original_to_internal[np.loadtxt(root / "corres" / f"{name}.vts", dtype=np.int64) - 1]
        out.append((geodesic_descriptor(s, cache=False), gt))
    (da, ga), (db, gb) = out
    ok = (ga >= 0) & (gb >= 0)
    pa, pb = da[ga[ok]], db[gb[ok]]
    matched = np.linalg.norm(pa - pb, axis=1).mean()
    random = np.linalg.norm(pa - pb[np.random.default_rng(0).permutation(len(pb))], axis=1).mean()
    assert matched / np.linalg.norm(pa, axis=1).mean() < 0.06
    assert matched < 0.25 * random

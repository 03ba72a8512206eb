"""Shared fixtures: analytic meshes made here, and the path to ../shared/data; the automatic
``data`` / ``blender`` markers (see tests/README.md)."""

from __future__ import annotations

import types
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]

# Fixtures whose users get a marker automatically: ``data_dir`` reads ../shared/data,
# ``addon`` / ``scene`` register the add-on on bpy.
DATA_FIXTURES = frozenset({"data_dir"})
BLENDER_FIXTURES = frozenset({"addon", "scene"})


def module_imports_bpy(module: types.ModuleType | None) -> bool:
    """True when a test module holds the bpy module as its global ``bpy`` (imported at the top)."""
    return isinstance(getattr(module, "bpy", None), types.ModuleType)


def pytest_collection_modifyitems(config, items):
    """Mark ``data`` every test that uses a fixture of ``DATA_FIXTURES`` (directly or through other
    fixtures) and ``blender`` every test that uses one of ``BLENDER_FIXTURES`` or lives in a module
    importing bpy at its top. Tests that reach the data or bpy another way carry the marker
    themselves (tests/test_markers.py checks that they do)."""
    for item in items:
        fixtures = set(getattr(item, "fixturenames", ()))
        if fixtures & DATA_FIXTURES and item.get_closest_marker("data") is None:
            item.add_marker(pytest.mark.data)
        needs_bpy = fixtures & BLENDER_FIXTURES or module_imports_bpy(getattr(item, "module", None))
        if needs_bpy and item.get_closest_marker("blender") is None:
            item.add_marker(pytest.mark.blender)


def shared_data_dir() -> Path | None:
    """``$NRP_DATA_DIR`` or ``../shared/data`` beside the repository, when present."""
    from nrp_core.datasets import find_shared_data

    return find_shared_data()


@pytest.fixture(scope="session")
def data_dir() -> Path:
    d = shared_data_dir()
    if d is None:
        pytest.skip("../shared/data is not present")
    return d


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path_factory, monkeypatch):
    """Every test gets its own cache directory: no test reads another's entries."""
    monkeypatch.setenv("NRP_CACHE_DIR", str(tmp_path_factory.mktemp("nrp-cache")))


def icosphere(subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit sphere: ``(V (n, 3) float64, F (m, 3) int64)``; 4 -> 2562 v, 5 -> 10242 v."""
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=subdivisions)
    return np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)


def join_meshes(*meshes: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Several ``(V (n_i, 3), F (m_i, 3))`` meshes as one: ``(V (sum n_i, 3), F (sum m_i, 3))``,
    each mesh's faces re-indexed after the vertices before it (separate components)."""
    vs, fs, off = [], [], 0
    for V, F in meshes:
        vs.append(V)
        fs.append(np.asarray(F) + off)
        off += len(V)
    return np.concatenate(vs), np.concatenate(fs)


def permuted_moved(V: np.ndarray, F: np.ndarray, seed: int = 0, scale: float = 3.0):
    """``scale`` x a rotated, shifted copy of ``(V, F)`` with shuffled vertices:
    ``(V2 (n, 3), F2 (m, 3), truth (n,) int64)``, source vertex i -> target ``truth[i]``."""
    rng = np.random.default_rng(seed)
    perm = rng.permutation(V.shape[0])
    inv = np.argsort(perm)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    if np.linalg.det(Q) < 0:
        Q[:, 0] *= -1
    V2 = scale * V[perm] @ Q.T + np.array([1.0, -2.0, 0.5])
    return V2, inv[F], inv


@pytest.fixture(scope="session")
def sphere10k():
    return icosphere(5)


@pytest.fixture(scope="session")
def sphere2k():
    return icosphere(4)


@pytest.fixture(scope="module")
def addon():
    """The nrp add-on registered on the real bpy module for one test module (skips without bpy)."""
    bpy = pytest.importorskip("bpy")
    import nrp_addon

    if hasattr(bpy.types, "NRP_OT_match"):
        pytest.skip("another copy of the nrp add-on is registered in this process")
    nrp_addon.register()
    yield nrp_addon
    nrp_addon.unregister()


@pytest.fixture
def scene(addon):
    """A fresh empty Blender scene with the add-on registered; emptied again afterwards."""
    import bpy
    from blender_helpers import fresh_scene

    fresh_scene()
    yield bpy.context.scene
    fresh_scene()

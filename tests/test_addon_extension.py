"""The installable extension: manifests, the bundled core wheel, the linux zip built,
validated by Blender's own tool, installed into a temporary extension repository and
run there (with the bundled scipy 1.15.3 / libigl / trimesh / nrp_core), and the
headless entry point.

The zip build downloads wheels (PyPI or its mirror); without network that test
skips. The four-platform build is ``benchmarks/bench_extension_build.py``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import numpy as np
import pytest

from nrp_core import extension_build as eb
from nrp_core.errors import NRPInputError

REPO = Path(__file__).resolve().parents[1]
HELPERS = Path(__file__).resolve().parent / "blender_helpers.py"


def _tool():
    try:
        return eb.find_blender_ext()
    except NRPInputError:
        pytest.skip("Blender's extension tool (in the bpy wheel) is not installed")


# ------------------------------------------------------------------ manifest
def test_manifests_are_one_and_blender_accepts_them():
    top = (REPO / "blender_manifest.toml").read_bytes()
    assert top == (REPO / "nrp_addon" / "blender_manifest.toml").read_bytes(), \
        "the top-level manifest must be a copy of nrp_addon/blender_manifest.toml"
    m = tomllib.loads(top.decode())
    assert m["blender_version_min"] == "4.2.0"
    assert m["license"] == ["SPDX:GPL-3.0-or-later"]
    assert set(m["permissions"]) == {"files"}
    assert set(m["platforms"]) == set(eb.PLATFORMS)
    assert "wheels" not in m  # the build adds them
    out = eb.validate(REPO / "nrp_addon", _tool())
    assert "Success" in out


def test_manifest_text_lists_platforms_and_wheels():
    text = eb.manifest_text(["linux-x64"], ["nrp_core-0.1.0-py3-none-any.whl", "scipy-1.15.3-cp311-cp311-win_amd64.whl"])
    m = tomllib.loads(text)
    assert m["platforms"] == ["linux-x64"]
    assert m["wheels"] == ["./wheels/nrp_core-0.1.0-py3-none-any.whl", "./wheels/scipy-1.15.3-cp311-cp311-win_amd64.whl"]
    assert m["id"] == eb.EXTENSION_ID


def test_numpy_is_never_bundled_and_scipy_fits_blender_42():
    names = [d for d, _ in eb.PLATFORM_WHEELS + eb.PURE_WHEELS]
    assert "numpy" not in names
    scipy_req = dict(eb.PLATFORM_WHEELS)["scipy"]
    major, minor = (int(x) for x in scipy_req.split("==")[1].split(".")[:2])
    assert (major, minor) <= (1, 15)  # 1.16+ needs numpy >= 1.25; Blender 4.2 ships 1.24


def test_bad_tool_path_is_a_clear_error(tmp_path):
    with pytest.raises(NRPInputError, match="is not a file. Fix:"):
        eb.find_blender_ext(tmp_path / "nope.py")
    with pytest.raises(NRPInputError, match="unknown platform"):
        eb.build(tmp_path, ["amiga-68k"])


def test_cli_reports_a_missing_tool_as_one_error_line(tmp_path, capsys):
    from nrp_core.cli import main

    code = main(["extension", "build", "-o", str(tmp_path), "--blender-ext", str(tmp_path / "nope.py")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("error: ") and "Fix:" in err[0]


def test_core_wheel_is_complete_reproducible_and_recorded(tmp_path):
    a = eb.build_core_wheel(tmp_path / "a")
    b = eb.build_core_wheel(tmp_path / "b")
    assert a.name == b.name and a.read_bytes() == b.read_bytes()
    src = {"nrp_core/" + p.relative_to(REPO / "nrp_core").as_posix() for p in (REPO / "nrp_core").rglob("*.py")
           if "__pycache__" not in p.parts}
    with zipfile.ZipFile(a) as z:
        names = set(z.namelist())
        assert src <= names
        assert not any("__pycache__" in n or n.startswith("nrp_addon") for n in names)
        record = z.read(next(n for n in names if n.endswith("/RECORD"))).decode().splitlines()
        import base64
        import hashlib

        for line in record:
            name, digest, size = line.rsplit(",", 2)
            if not digest:
                continue
            data = z.read(name)
            assert int(size) == len(data)
            assert digest == "sha256=" + base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
        assert "Tag: py3-none-any" in z.read(next(n for n in names if n.endswith("/WHEEL"))).decode()


_ONLY_BUNDLED = r"""
import sys
import numpy as np, trimesh
from nrp_core.mesh import make_shape
from nrp_core.match import match_shapes
m = trimesh.creation.icosphere(2)
V = np.asarray(m.vertices); F = np.asarray(m.faces)
r = match_shapes(make_shape(V * [1.3, 1, 0.8], F), make_shape(V, F), mode="auto")
assert r.target.shape == (len(V),)
import importlib
try:
    from nrp_core.parts import find_parts
except ModuleNotFoundError as e:
    if not e.name.startswith("nrp_core"):
        raise
else:
    find_parts(make_shape(V, F), make_shape(V * [1.3, 1, 0.8], F), k=1)
for mod in ("nrp_core.parts", "nrp_core.puzzle", "nrp_core.transfer"):
    try:
        importlib.import_module(mod)
    except ModuleNotFoundError as e:
        if not e.name.startswith("nrp_core"):
            raise
print("ok", sys.path)
"""


def test_add_on_code_paths_need_only_the_bundled_packages(tmp_path):
    """The core's matching runs with only what Blender has: the standard library,
    Blender's numpy and the bundled wheels (scipy, libigl, trimesh, nrp_core)."""
    import importlib.util

    site = tmp_path / "site"
    site.mkdir()
    for top in ("numpy", "scipy", "igl", "trimesh"):
        pkg = Path(importlib.util.find_spec(top).submodule_search_locations[0])
        (site / top).symlink_to(pkg)
        libs = pkg.parent / f"{top}.libs"
        if libs.is_dir():
            (site / libs.name).symlink_to(libs)
    (site / "nrp_core").symlink_to(REPO / "nrp_core")
    code = f"import sys; sys.path.insert(0, {str(site)!r}); exec(compile({_ONLY_BUNDLED!r}, 'check', 'exec'))"
    proc = subprocess.run([sys.executable, "-S", "-s", "-c", code], capture_output=True, text=True, timeout=300,
                          env={"NRP_CACHE_DIR": str(tmp_path / "cache"), "PATH": os.environ.get("PATH", "")},
                          cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.startswith("ok") and "site-packages" not in proc.stdout


# --------------------------------------------------- the linux zip, installed
@pytest.fixture(scope="module")
def linux_zip(tmp_path_factory):
    _tool()
    out = tmp_path_factory.mktemp("zips")
    cache = Path(os.environ.get("NRP_WHEEL_CACHE", tmp_path_factory.mktemp("wheels")))
    try:
        res = eb.build(out, ["linux-x64"], wheel_cache=cache)
    except NRPInputError as exc:
        if "could not download" in str(exc):
            pytest.skip(f"no network for the wheel downloads: {exc}")
        raise
    return res


@pytest.mark.blender
def test_linux_zip_builds_validates_installs_and_runs(linux_zip, tmp_path):
    pytest.importorskip("bpy")
    z = linux_zip.zips["linux-x64"]
    assert z.name == "nrp-0.1.0-linux_x64.zip"
    assert "Success" in linux_zip.validated["linux-x64"]
    with zipfile.ZipFile(z) as zf:
        names = zf.namelist()
        manifest = tomllib.loads(zf.read("blender_manifest.toml").decode())
    wheels = [n for n in names if n.endswith(".whl")]
    dists = sorted(Path(w).name.split("-")[0] for w in wheels)
    assert dists == ["libigl", "nrp_core", "scipy", "trimesh"]
    assert not any("win_amd64" in w or "macosx" in w for w in wheels)
    assert manifest["build"]["generated"]["platforms"] == ["linux-x64"]
    assert "__init__.py" in names and not any("__pycache__" in n for n in names)

    ures, repo, out = tmp_path / "user", tmp_path / "repo", tmp_path / "out"
    for d in (ures, repo, out):
        d.mkdir()
    env = {**os.environ, "BLENDER_USER_RESOURCES": str(ures), "NRP_CACHE_DIR": str(tmp_path / "cache")}
    proc = subprocess.run([sys.executable, str(HELPERS), "install-check", str(z), str(repo), str(out)],
                          capture_output=True, text=True, timeout=600, env=env, cwd=tmp_path)
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-3000:]
    info = json.loads((out / "info.json").read_text())
    assert info["check"] == [True, True]  # enabled as bl_ext.nrp_test.nrp
    assert info["preloaded"] == []
    assert info["scipy"] == "1.15.3"  # the bundled wheel, not this venv's
    for mod, path in info["paths"].items():
        assert path.startswith(info["site"]), f"{mod} came from {path}, not from the extension's wheels"
    assert {"match", "transfer", "clear", "show_colors", "color_material"} <= set(info["registered"])
    for op, ret in info["ops"].items():
        assert ret == ["FINISHED"], (op, ret)
    assert info["after_clear"] == [] and info["disabled_ok"]
    assert info["prefs_cache_dir"] == str(out / "cache")  # the add-on preference reaches the core

    saved, reloaded = np.load(out / "saved.npz"), np.load(out / "reloaded.npz")
    assert sorted(saved.files) == sorted(reloaded.files)
    for k in saved.files:
        assert np.array_equal(saved[k], reloaded[k]), k
    expect = {"nrp_color/FLOAT_COLOR/POINT": 4, "nrp_match/INT/POINT": 1, "nrp_confidence/FLOAT/POINT": 1, "nrp_part/INT/POINT": 1}
    for ob in ("Source", "Reference"):
        for key, width in expect.items():
            assert saved[f"{ob}/{key}"].shape == (162 * width,)
        assert str(saved[f"{ob}/active_color"]) == "nrp_color"
    assert str(saved["Source/partner"]) == "Reference"
    core = np.load(out / "core.npz")  # the Map nrp_core returned inside the installed extension ...
    assert np.array_equal(core["written_match"], core["target"])  # ... is what landed on the mesh
    assert np.array_equal(core["written_confidence"], core["confidence"])
    m = saved["Source/nrp_match/INT/POINT"].astype(np.int64)
    assert m.min() >= -1 and m.max() < 162
    assert info["transfer_exact"]


@pytest.mark.blender
def test_zip_ships_the_checkouts_add_on_sources(linux_zip):
    z = linux_zip.zips["linux-x64"]
    with zipfile.ZipFile(z) as zf:
        for p in (REPO / "nrp_addon").glob("*.py"):
            assert zf.read(p.name) == p.read_bytes(), p.name


# ------------------------------------------------------------------ headless
@pytest.mark.blender
def test_headless_entry_point_matches_a_saved_blend(tmp_path):
    bpy = pytest.importorskip("bpy")
    from blender_helpers import add_mesh, fresh_scene
    from conftest import icosphere

    fresh_scene()
    V, F = icosphere(2)
    add_mesh("Source", V * [1.3, 1.0, 0.8], F)
    add_mesh("Reference", V, F)
    blend = tmp_path / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    fresh_scene()
    out = tmp_path / "out.blend"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    cmd = [sys.executable, "-m", "nrp_addon.headless", str(blend), "--source", "Source", "--target", "Reference",
           "-o", str(out), "--mode", "full"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "wrote" in proc.stdout and "% matched" in proc.stdout
    bpy.ops.wm.open_mainfile(filepath=str(out))
    for name in ("Source", "Reference"):
        me = bpy.data.objects[name].data
        assert {"nrp_color", "nrp_match", "nrp_confidence", "nrp_part"} <= set(me.attributes.keys())
    fresh_scene()
    bad = subprocess.run(cmd[:5] + ["Nope"] + cmd[6:], capture_output=True, text=True, timeout=600, env=env, cwd=tmp_path)
    assert bad.returncode == 2
    assert "error: no object named 'Nope' in the scene" in bad.stderr and "Fix:" in bad.stderr

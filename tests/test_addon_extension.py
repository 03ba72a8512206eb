"""The installable extension: manifests, the wheel lists (derived from pyproject.toml's
core dependencies, checked without network), the bundled core wheel, the linux zip
built, validated by Blender's own tool, installed into a temporary extension repository
and run there (with the bundled scipy 1.15.3 / libigl / trimesh / robust_laplacian /
threadpoolctl / cholespy / nrp_core), also in a bpy process that has only Blender's own
packages (``tests/bundled_blender.py``) on FAUST_r and awkward meshes, the README's
Python snippet, and the headless entry point.

The zip build downloads wheels (PyPI or its mirror; ``$NRP_WHEEL_CACHE`` reuses a
folder); without network those tests skip. The four-platform build is
``benchmarks/bench_extension_build.py``; the 20-pair FAUST_r comparison with
`nrp match` is ``benchmarks/bench_extension_match.py``.
"""

from __future__ import annotations

import json
import os
import re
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
@pytest.mark.blender
def test_manifests_are_one_and_blender_accepts_them():
    top = (REPO / "blender_manifest.toml").read_bytes()
    assert top == (REPO / "nrp_addon" / "blender_manifest.toml").read_bytes(), (
        "the top-level manifest must be a copy of nrp_addon/blender_manifest.toml"
    )
    m = tomllib.loads(top.decode())
    assert m["blender_version_min"] == "4.2.0"
    assert m["license"] == ["SPDX:GPL-3.0-or-later"]
    assert set(m["permissions"]) == {"files"}
    assert set(m["platforms"]) == set(eb.PLATFORMS)
    assert "wheels" not in m  # the build adds them
    out = eb.validate(REPO / "nrp_addon", _tool())
    assert "Success" in out


def test_manifest_text_lists_platforms_and_wheels():
    text = eb.manifest_text(
        ["linux-x64"], ["nrp_core-0.1.0-py3-none-any.whl", "scipy-1.15.3-cp311-cp311-win_amd64.whl"]
    )
    m = tomllib.loads(text)
    assert m["platforms"] == ["linux-x64"]
    assert m["wheels"] == [
        "./wheels/nrp_core-0.1.0-py3-none-any.whl",
        "./wheels/scipy-1.15.3-cp311-cp311-win_amd64.whl",
    ]
    assert m["id"] == eb.EXTENSION_ID


def test_numpy_is_never_bundled_and_scipy_fits_blender_42():
    names = [d for d, _ in eb.PLATFORM_WHEELS + eb.PURE_WHEELS]
    assert "numpy" not in names
    scipy_req = dict(eb.PLATFORM_WHEELS)["scipy"]
    major, minor = (int(x) for x in scipy_req.split("==")[1].split(".")[:2])
    assert (major, minor) <= (1, 15)  # 1.16+ needs numpy >= 1.25; Blender 4.2 ships 1.24


def _pyproject_dependencies() -> list[str]:
    return list(tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["dependencies"])


def test_fallback_dependency_list_equals_pyproject():
    """Without pyproject.toml (nrp_core installed from a wheel) the module's own list is used: it must not drift."""
    assert list(eb.CORE_DEPENDENCIES) == _pyproject_dependencies()
    assert eb.core_dependencies() == _pyproject_dependencies()
    assert eb.core_dependencies(REPO / "no-such-pyproject.toml") == list(eb.CORE_DEPENDENCIES)


def test_every_core_dependency_is_bundled_on_every_platform():
    """No network: each platform's wheel list holds every [project].dependencies entry of
    pyproject.toml except numpy (Blender's), pinned to a version that satisfies it."""
    from packaging.requirements import Requirement

    reqs = {eb.normalize_name(r): Requirement(r) for r in _pyproject_dependencies()}
    assert "robust_laplacian" in reqs and "threadpoolctl" in reqs
    plan = eb.wheel_plan()
    assert set(plan) == set(eb.PLATFORMS) == {"linux-x64", "windows-x64", "macos-arm64", "macos-x64"}
    for plat, specs in plan.items():
        dists = {s.dist for s in specs}
        missing = set(reqs) - eb.BLENDER_SHIPS - dists
        assert not missing, f"{plat}: core dependencies {sorted(missing)} of pyproject.toml are not bundled"
        assert "numpy" not in dists
        assert "cholespy" in dists  # the optional fast solver, where a wheel exists (checked at build time)
        for s in specs:
            assert s.pinned, f"{s.dist} has no pin in WHEEL_PINS"
            if s.dist in reqs:
                assert reqs[s.dist].specifier.contains(eb.WHEEL_PINS[s.dist]), (s.dist, eb.WHEEL_PINS[s.dist])
            assert not s.optional or s.dist not in reqs
    kinds = {s.dist: s.pure for s in eb.wheel_specs()}
    assert kinds["robust_laplacian"] is False and kinds["cholespy"] is False  # compiled: one wheel per platform
    assert kinds["threadpoolctl"] is True and kinds["trimesh"] is True  # pure: one wheel for all
    assert eb.RUNTIME_MODULES["robust_laplacian"] == "robust_laplacian" and eb.RUNTIME_MODULES["igl"] == "libigl"


def test_a_new_core_dependency_reaches_every_platforms_list():
    deps = _pyproject_dependencies() + ["Some-New.Dep>=2.1"]
    for specs in eb.wheel_plan(dependencies=deps).values():
        new = [s for s in specs if s.dist == "some_new_dep"]
        assert len(new) == 1 and not new[0].pinned and new[0].requirement == "Some-New.Dep>=2.1"


def test_core_wheel_metadata_requires_the_core_dependencies(tmp_path):
    w = eb.build_core_wheel(tmp_path)
    with zipfile.ZipFile(w) as z:
        meta = z.read(next(n for n in z.namelist() if n.endswith("/METADATA"))).decode()
    got = [ln.split(":", 1)[1].strip() for ln in meta.splitlines() if ln.startswith("Requires-Dist:")]
    assert got == _pyproject_dependencies()


@pytest.mark.blender
@pytest.mark.slow
def test_build_leaves_out_an_optional_wheel_with_no_platform_wheel(tmp_path, monkeypatch):
    """No network (downloads faked): cholespy missing for one platform is left out of that
    zip only, and reported; the required wheels are in every zip."""
    tool = _tool()
    calls = []

    def fake_download(requirement, dest, platform_tags, log, optional=False):
        calls.append((requirement, platform_tags[0] if platform_tags else None))
        dist, version = eb.normalize_name(requirement), requirement.split("==")[1]
        if dist == "cholespy" and platform_tags == eb.PLATFORM_TAGS["macos-x64"]:
            assert optional
            return None
        tag = f"cp311-cp311-{platform_tags[0]}" if platform_tags else "py3-none-any"
        dest.mkdir(parents=True, exist_ok=True)
        path = dest / f"{dist}-{version}-{tag}.whl"
        with zipfile.ZipFile(path, "w") as zf:
            zf.writestr(f"{dist}/__init__.py", "")
        return path

    monkeypatch.setattr(eb, "_pip_download", fake_download)
    res = eb.build(tmp_path / "out", ["linux-x64", "macos-x64"], wheel_cache=tmp_path / "cache", blender_ext=tool)
    assert res.skipped == {"linux-x64": [], "macos-x64": ["cholespy"]}
    required = {eb.normalize_name(r) for r in _pyproject_dependencies()} - eb.BLENDER_SHIPS
    for plat, z in res.zips.items():
        with zipfile.ZipFile(z) as zf:
            listed = tomllib.loads(zf.read("blender_manifest.toml").decode())["build"]["generated"]["wheels"]
        dists = {Path(w).name.split("-")[0] for w in listed}
        assert required | {"nrp_core"} <= dists, plat
        assert ("cholespy" in dists) == (plat == "linux-x64"), plat
    pure = [r for r, tag in calls if tag is None]
    assert sorted(pure) == sorted(f"{d}=={eb.WHEEL_PINS[d]}" for d in ("threadpoolctl", "trimesh"))  # once for all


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
    src = {
        "nrp_core/" + p.relative_to(REPO / "nrp_core").as_posix()
        for p in (REPO / "nrp_core").rglob("*.py")
        if "__pycache__" not in p.parts
    }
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


@pytest.mark.slow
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
    proc = subprocess.run(
        [sys.executable, "-S", "-s", "-c", code],
        capture_output=True,
        text=True,
        timeout=300,
        env={"NRP_CACHE_DIR": str(tmp_path / "cache"), "PATH": os.environ.get("PATH", "")},
        cwd=tmp_path,
    )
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
@pytest.mark.slow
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
    skipped = linux_zip.skipped["linux-x64"]
    assert dists == sorted({s.dist for s in eb.wheel_specs()} - set(skipped) | {"nrp_core"})
    assert {"robust_laplacian", "threadpoolctl", "scipy", "libigl", "trimesh"} <= set(dists)
    assert not any("win_amd64" in w or "macosx" in w for w in wheels)
    assert manifest["build"]["generated"]["platforms"] == ["linux-x64"]
    assert "__init__.py" in names and not any("__pycache__" in n for n in names)

    ures, repo, out = tmp_path / "user", tmp_path / "repo", tmp_path / "out"
    for d in (ures, repo, out):
        d.mkdir()
    env = {**os.environ, "BLENDER_USER_RESOURCES": str(ures), "NRP_CACHE_DIR": str(tmp_path / "cache")}
    proc = subprocess.run(
        [sys.executable, str(HELPERS), "install-check", str(z), str(repo), str(out)],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
        cwd=tmp_path,
    )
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
    # by default the cache lives in the extension's user folder, with a size limit
    assert info["default_cache"] == [info["extension_user_cache"], 1024 * 2**20]
    assert info["extension_user_cache"].startswith(str(ures))

    saved, reloaded = np.load(out / "saved.npz"), np.load(out / "reloaded.npz")
    assert sorted(saved.files) == sorted(reloaded.files)
    for k in saved.files:
        assert np.array_equal(saved[k], reloaded[k]), k
    expect = {
        "nrp_color/FLOAT_COLOR/POINT": 4,
        "nrp_match/INT/POINT": 1,
        "nrp_confidence/FLOAT/POINT": 1,
        "nrp_part/INT/POINT": 1,
    }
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
@pytest.mark.slow
def test_zip_ships_the_checkouts_add_on_sources(linux_zip):
    z = linux_zip.zips["linux-x64"]
    with zipfile.ZipFile(z) as zf:
        shipped = [p for p in (REPO / "nrp_addon").rglob("*.py") if "__pycache__" not in p.parts]
        assert any(p.parent.name == "tasks" for p in shipped)  # the tasks subpackage too
        for p in shipped:
            name = p.relative_to(REPO / "nrp_addon").as_posix()
            assert zf.read(name) == p.read_bytes(), name


# ------------------------------- the linux zip in a Blender that has only numpy
def _faust(data_dir, name):
    import trimesh

    root = data_dir / "faust_r_5k"
    m = trimesh.load(root / "off" / f"{name}.off", process=False, maintain_order=True)
    return np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)


def _faust_error(data_dir, match, a="tr_reg_010", b="tr_reg_000"):
    """Mean geodesic error (per sqrt(area)) of FAUST_r ``a`` -> ``b`` over the ground-truth points of ``a``."""
    from nrp_core.datasets import bcicp_ground_truth
    from nrp_core.evaluate import evaluate_map
    from nrp_core.mesh import load_shape

    root = data_dir / "faust_r_5k"
    tgt = load_shape(root / "off" / f"{b}.off")
    n = len(_faust(data_dir, a)[0])
    gt = bcicp_ground_truth(root / "corres" / f"{a}.vts", root / "corres" / f"{b}.vts", n)
    gt = np.concatenate([gt, -np.ones(len(match) - n, np.int64)])  # extra vertices (spheres): no ground truth
    return evaluate_map(np.asarray(match, np.int64), gt, tgt)["mean_error"]


def _fin_sphere():
    """A stretched icosphere with a fin: one triangle on an edge that already has two, so the
    mesh is non-manifold and nrp_core must use robust_laplacian's tufted Laplacian."""
    from conftest import icosphere

    V, F = icosphere(3)
    a, b = F[0, 0], F[0, 1]
    V2 = np.vstack([V * [1.3, 1.0, 0.8], (V[a] + V[b]) / 2 * 1.3])
    return V2, np.vstack([F, [[a, b, len(V)]]]), V, F


@pytest.mark.blender
@pytest.mark.data
@pytest.mark.slow
def test_linux_zip_matches_faust_and_awkward_meshes_with_only_blenders_packages(linux_zip, data_dir, tmp_path):
    """The shipped zip, installed by Blender's own installer into a bpy process whose
    sys.path holds only the bpy module, numpy and requests' family (what Blender ships):
    Match on (a) FAUST_r tr_reg_010 -> tr_reg_000 (tufted Laplacian, the pair that failed
    with ModuleNotFoundError: robust_laplacian), (b) that body plus two small spheres in one
    mesh, (c) a non-manifold (fin) sphere. Every package the add-on imports must come from
    the zip, and (a) must be as accurate as `nrp match` (1.28 on this pair)."""
    pytest.importorskip("bpy")
    if not (data_dir / "faust_r_5k").is_dir():
        pytest.skip("FAUST_r (faust_r_5k) is not in the shared data")
    import trimesh
    from bundled_blender import ATTRIBUTES, BUNDLED, readme_snippet, run_in_blender, save_mesh
    from conftest import icosphere

    from nrp_core.mesh import make_shape
    from nrp_core.spectral.laplacian import resolve_method

    meshes = tmp_path / "meshes"
    meshes.mkdir()
    Vs, Fs = _faust(data_dir, "tr_reg_010")
    Vt, Ft = _faust(data_dir, "tr_reg_000")
    ball = trimesh.creation.icosphere(2)
    bv, bf = np.asarray(ball.vertices) * 0.05, np.asarray(ball.faces)
    Vb = np.vstack([Vs, bv + [0.45, 0.6, 0.0], bv + [-0.45, 0.6, 0.0]])
    Fb = np.vstack([Fs, bf + len(Vs), bf + len(Vs) + len(bv)])
    Vfin, Ffin, Vsph, Fsph = _fin_sphere()
    assert resolve_method(make_shape(Vs, Fs)) == "tufted" and resolve_method(make_shape(Vfin, Ffin)) == "tufted"
    jobs = [
        {"name": "faust", "source": save_mesh(meshes / "s.npz", Vs, Fs), "target": save_mesh(meshes / "t.npz", Vt, Ft)},
        {"name": "components", "source": save_mesh(meshes / "b.npz", Vb, Fb), "target": str(meshes / "t.npz")},
        {
            "name": "fin",
            "source": save_mesh(meshes / "fin.npz", Vfin, Ffin),
            "target": save_mesh(meshes / "sph.npz", Vsph, Fsph),
        },
        # the interactive path: the worker process must find the zip's packages too
        {"name": "fin_process", "source": str(meshes / "fin.npz"), "target": str(meshes / "sph.npz"), "via": "process"},
    ]
    Va, Fa = icosphere(2)
    readme = {
        "code": readme_snippet(),
        "a": save_mesh(meshes / "a.npz", Va * [1.3, 1.0, 0.8], Fa),
        "b": save_mesh(meshes / "bb.npz", Va, Fa),
    }
    info = run_in_blender(linux_zip.zips["linux-x64"], tmp_path / "run", jobs, readme=readme, timeout=1200)
    assert info.get("ok"), (info.get("traceback"), info["stdout_tail"], info["stderr_tail"])

    # only Blender's packages before the install; everything else from the zip's wheels
    assert not any("site-packages" in p for p in info["sys_path_at_start"]), info["sys_path_at_start"]
    assert not any(info["importable_before"].values()), info["importable_before"]
    assert info["check"] == [True, True] and info["module"] == "bl_ext.user_default.nrp"
    assert info["site"] in info["sys_path"]
    want = set(BUNDLED) - set(linux_zip.skipped["linux-x64"])
    assert {"robust_laplacian", "scipy", "igl", "nrp_core"} <= set(info["imported_by_runs"]), info["imported_by_runs"]
    for mod in want:
        path = info["modules"][mod]
        assert path and path.startswith(info["site"]), f"{mod} came from {path}, not from the zip's wheels"
    assert info["versions"]["scipy"] == eb.WHEEL_PINS["scipy"]

    n_t = len(Vt)
    assert info["jobs"]["fin_process"]["job_class"] == "ProcessJob"
    assert info["cache_before_clear"][1] > 0 and info["clear_cache"] == ["FINISHED"]
    assert info["cache_after_clear"] == [0, 0]
    fin = np.load(tmp_path / "run" / "out" / "fin.npz")
    fin_process = np.load(tmp_path / "run" / "out" / "fin_process.npz")
    assert np.array_equal(fin["Source/nrp_match"], fin_process["Source/nrp_match"])  # the same computation
    for name, n_src in (("faust", len(Vs)), ("components", len(Vb)), ("fin", len(Vfin)), ("fin_process", len(Vfin))):
        rec = info["jobs"][name]
        assert rec.get("ret") == ["FINISHED"], (name, rec)
        assert rec["n_vertices"][0] == n_src
        arrays = np.load(tmp_path / "run" / "out" / f"{name}.npz")
        for ob in ("Source", "Reference"):
            assert {f"{ob}/{a}" for a in ATTRIBUTES} <= set(arrays.files), (name, ob, arrays.files)
        assert rec["layout"]["Source/nrp_color"] == ["FLOAT_COLOR", "POINT"]
        match = arrays["Source/nrp_match"]
        assert match.shape == (n_src,) and arrays["Source/nrp_color"].shape == (n_src, 4)
        assert match.min() >= -1 and match.max() < (n_t if name != "fin" else len(Vsph))
        conf = arrays["Source/nrp_confidence"]
        assert np.all((conf >= 0) & (conf <= 1))
        assert rec["matched_fraction"] > 0.9, (name, rec)
    err = _faust_error(data_dir, np.load(tmp_path / "run" / "out" / "faust.npz")["Source/nrp_match"])
    assert err < 0.025, err  # `nrp match` in the venv: 0.0128; a flipped map ~0.3
    err_b = _faust_error(data_dir, np.load(tmp_path / "run" / "out" / "components.npz")["Source/nrp_match"])
    assert err_b < 0.04, err_b  # the body's points (`nrp match`: 0.021)

    # the README's Python snippet, verbatim, inside this Blender
    rd = info["readme"]
    assert rd["ok"], rd.get("traceback")
    assert rd["out_blend"] and set(ATTRIBUTES) <= set(rd["attributes"]["A"]), rd
    assert _printed_fraction(rd["stdout"]) > 0.9


def _printed_fraction(stdout: str) -> float:
    """The matched fraction the snippet prints (Blender's own lines, e.g. 'Read blend: ...', skipped)."""
    nums = [ln.strip() for ln in stdout.splitlines() if re.fullmatch(r"\s*[0-9.]+\s*", ln)]
    assert len(nums) == 1, stdout[-2000:]
    return float(nums[0])


def _save_sphere_pair(path, source: str, target: str) -> None:
    """A .blend with a stretched icosphere ``source`` and the icosphere ``target``; the scene is left empty."""
    import bpy
    from blender_helpers import add_mesh, fresh_scene
    from conftest import icosphere

    fresh_scene()
    V, F = icosphere(2)
    add_mesh(source, V * [1.3, 1.0, 0.8], F)
    add_mesh(target, V, F)
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    fresh_scene()


@pytest.mark.blender
@pytest.mark.slow
def test_readme_snippet_runs_from_a_checkout(tmp_path):
    """The README's Headless Python block, as written, with the bpy module and this checkout."""
    bpy = pytest.importorskip("bpy")
    from blender_helpers import fresh_scene
    from bundled_blender import readme_snippet

    _save_sphere_pair(tmp_path / "scene.blend", "A", "B")
    env = {**os.environ, "PYTHONPATH": str(REPO), "NRP_CACHE_DIR": str(tmp_path / "cache")}
    proc = subprocess.run(
        [sys.executable, "-c", readme_snippet()], capture_output=True, text=True, timeout=600, env=env, cwd=tmp_path
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert _printed_fraction(proc.stdout) > 0.9
    assert (tmp_path / "out.blend").is_file()
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "out.blend"))
    assert {"nrp_color", "nrp_match", "nrp_confidence", "nrp_part"} <= set(bpy.data.objects["A"].data.attributes.keys())
    fresh_scene()


@pytest.mark.blender
@pytest.mark.slow
def test_headless_is_an_attribute_of_the_package():
    """``nrp_addon.headless`` works after a plain ``import nrp_addon`` (the README's one-call form)."""
    pytest.importorskip("bpy")
    proc = subprocess.run(
        [sys.executable, "-c", "import nrp_addon; print(nrp_addon.headless.match_blend.__name__)"],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    assert proc.returncode == 0 and proc.stdout.strip() == "match_blend", proc.stderr[-2000:]
    import nrp_addon

    with pytest.raises(AttributeError):
        nrp_addon.no_such_thing  # noqa: B018


# ------------------------------------------------------------------ headless
@pytest.mark.blender
@pytest.mark.slow
def test_headless_entry_point_matches_a_saved_blend(tmp_path):
    bpy = pytest.importorskip("bpy")
    from blender_helpers import fresh_scene

    blend = tmp_path / "scene.blend"
    _save_sphere_pair(blend, "Source", "Reference")
    out = tmp_path / "out.blend"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    cmd = [
        sys.executable,
        "-m",
        "nrp_addon.headless",
        str(blend),
        "--source",
        "Source",
        "--target",
        "Reference",
        "-o",
        str(out),
        "--mode",
        "full",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "wrote" in proc.stdout and "% matched" in proc.stdout
    bpy.ops.wm.open_mainfile(filepath=str(out))
    for name in ("Source", "Reference"):
        me = bpy.data.objects[name].data
        assert {"nrp_color", "nrp_match", "nrp_confidence", "nrp_part"} <= set(me.attributes.keys())
    fresh_scene()
    bad = subprocess.run(
        cmd[:5] + ["Nope"] + cmd[6:], capture_output=True, text=True, timeout=600, env=env, cwd=tmp_path
    )
    assert bad.returncode == 2
    assert "error: no object named 'Nope' in the scene" in bad.stderr and "Fix:" in bad.stderr

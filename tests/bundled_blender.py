"""A fresh Blender (bpy module) process that sees only what Blender ships, with an
extension zip installed by Blender's own installer: does the zip bundle everything the
add-on imports?

The child runs ``python -I -S`` (no site-packages, no ``PYTHON*`` variables, no script
folder) with one extra ``sys.path`` entry: a folder of symlinks to what a Blender
release ships besides the standard library: the ``bpy`` module's folder (its
``__init__.so`` with ``lib/`` and the ``5.0/`` scripts), ``numpy`` (+ ``numpy.libs``)
and requests' family (``requests``, ``urllib3``, ``idna``, ``charset_normalizer``,
``certifi``). Blender's installer (``bpy.ops.extensions.package_install_files``)
unpacks the zip's wheels into ``<user>/extensions/.local/lib/python3.11/site-packages``
and puts that folder on ``sys.path`` itself, as inside Blender. So scipy, libigl,
trimesh, robust_laplacian, threadpoolctl, cholespy and nrp_core can only come from the
zip.

Parent side (no bpy import; used by ``tests/test_addon_extension.py`` and
``benchmarks/bench_extension_match.py``): :func:`run_in_blender`. Child side:
``python -I -S tests/bundled_blender.py SITE SPEC.json``.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
#: What a Blender 4.2-5.0 release ships besides the standard library (top-level names).
BLENDER_SHIPS = ("bpy", "numpy", "requests", "urllib3", "idna", "charset_normalizer", "certifi")
#: Import names the zip must supply (besides the add-on itself).
BUNDLED = ("nrp_core", "scipy", "igl", "trimesh", "robust_laplacian", "threadpoolctl", "cholespy")
ATTRIBUTES = ("nrp_color", "nrp_match", "nrp_confidence", "nrp_part")


# ---------------------------------------------------------------- parent side
def blender_only_site(folder: str | os.PathLike) -> Path:
    """``folder`` filled with symlinks to :data:`BLENDER_SHIPS` (and their ``.libs``) of this Python."""
    import importlib.util

    site = Path(folder)
    site.mkdir(parents=True, exist_ok=True)
    for top in BLENDER_SHIPS:
        spec = importlib.util.find_spec(top)  # locates, does not import
        if spec is None or not spec.submodule_search_locations:
            raise RuntimeError(f"{top} is not installed in {sys.executable}")
        pkg = Path(list(spec.submodule_search_locations)[0])
        (site / top).symlink_to(pkg, target_is_directory=True)
        libs = pkg.parent / f"{top}.libs"
        if libs.is_dir():
            (site / libs.name).symlink_to(libs, target_is_directory=True)
    return site


def readme_snippet(readme: str | os.PathLike = REPO / "README.md") -> str:
    """The ```python block after "From Python:" in the README's Headless section."""
    text = Path(readme).read_text(encoding="utf-8")
    head = text.index("### Headless")
    m = re.compile(r"From Python:\s*\n+```python\n(.*?)```", re.S).search(text, head)
    if m is None:
        raise AssertionError("README.md: no ```python block after 'From Python:' in the Headless section")
    return m.group(1)


def save_mesh(path: str | os.PathLike, V, F) -> str:
    import numpy as np

    np.savez(path, V=np.asarray(V, dtype=np.float64), F=np.asarray(F, dtype=np.int64))
    return str(path)


def run_in_blender(
    zip_path: str | os.PathLike,
    work: str | os.PathLike,
    jobs: list[dict],
    *,
    readme: dict | None = None,
    repo: str = "user_default",
    timeout: float = 1800,
) -> dict:
    """Install ``zip_path`` in a Blender-only child process, run Match on every job, return its record.

    ``jobs``: ``{"name", "source": npz, "target": npz, "mode"}`` (npz with ``V``, ``F``);
    each job's mesh attributes land in ``<work>/out/<name>.npz`` as ``Source/<attr>`` and
    ``Reference/<attr>``. ``readme``: ``{"code", "a": npz, "b": npz}`` runs ``code`` in a
    folder holding ``scene.blend`` with objects A and B. The record holds ``returncode``,
    the child's output tails, and what the child wrote to ``info.json``.
    """
    work = Path(work)
    out = work / "out"
    for d in (work / "user", out):
        d.mkdir(parents=True, exist_ok=True)
    site = blender_only_site(work / "blender_site")
    spec = {
        "zip": str(Path(zip_path).resolve()),
        "repo": repo,
        "out": str(out),
        "jobs": jobs,
        "readme": readme,
        "helpers": str(Path(__file__).resolve().parent / "blender_helpers.py"),
    }
    (work / "spec.json").write_text(json.dumps(spec, indent=1))
    env = {
        "PATH": os.environ.get("PATH", "/usr/bin:/bin"),
        "HOME": str(work),
        "BLENDER_USER_RESOURCES": str(work / "user"),
        "NRP_CACHE_DIR": str(work / "cache"),
    }
    for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "TMPDIR"):
        if k in os.environ:
            env[k] = os.environ[k]
    cmd = [sys.executable, "-I", "-S", str(Path(__file__).resolve()), str(site), str(work / "spec.json")]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env, cwd=work)
    info_path = out / "info.json"
    info = json.loads(info_path.read_text()) if info_path.is_file() else {}
    info.update(returncode=proc.returncode, stdout_tail=proc.stdout[-4000:], stderr_tail=proc.stderr[-4000:])
    return info


# ----------------------------------------------------------------- child side
def _child(site: str, spec_path: str) -> None:
    import importlib
    import importlib.util
    import io
    import time
    import traceback
    from contextlib import redirect_stdout

    sys.path.insert(0, site)
    spec = json.loads(Path(spec_path).read_text())
    out = Path(spec["out"])
    info: dict = {"sys_path_at_start": list(sys.path), "jobs": {}}
    try:
        # nothing the zip must bring may be importable yet
        info["importable_before"] = {m: importlib.util.find_spec(m) is not None for m in BUNDLED + ("nrp_addon",)}
        import bpy
        import numpy as np

        addon_utils = importlib.import_module("addon_utils")  # on sys.path only once bpy is imported

        hs = importlib.util.spec_from_file_location("_nrp_blender_helpers", spec["helpers"])
        helpers = importlib.util.module_from_spec(hs)
        hs.loader.exec_module(helpers)

        repo = spec["repo"]
        if bpy.context.preferences.extensions.repos.get(repo) is None:
            bpy.context.preferences.extensions.repos.new(
                name=repo, module=repo, custom_directory=str(out.parent / "repo")
            )
        t0 = time.perf_counter()
        bpy.ops.extensions.package_install_files(filepath=spec["zip"], repo=repo, enable_on_install=True)
        info["install_seconds"] = time.perf_counter() - t0
        module = f"bl_ext.{repo}.nrp"
        info["module"] = module
        info["check"] = list(addon_utils.check(module))
        local = (
            Path(bpy.utils.user_resource("EXTENSIONS"))
            / ".local"
            / "lib"
            / f"python{sys.version_info.major}.{sys.version_info.minor}"
            / "site-packages"
        )
        info["site"] = str(local)
        info["sys_path"] = list(sys.path)
        bpy.context.preferences.addons[module].preferences.cache_dir = str(out.parent / "cache")
        info["numpy"] = np.__version__
        info["bpy"] = ".".join(map(str, bpy.app.version))

        for job in spec["jobs"]:
            rec: dict = {}
            info["jobs"][job["name"]] = rec
            helpers.fresh_scene()
            objs = []
            for obname, key in (("Source", "source"), ("Reference", "target")):
                d = np.load(job[key])
                objs.append(helpers.add_mesh(obname, d["V"], d["F"]))
            helpers.select(objs, objs[1])  # the reference is the active object
            rec["n_vertices"] = [len(o.data.vertices) for o in objs]
            t0 = time.perf_counter()
            try:
                if job.get("via") == "process":  # the UI's path: the add-on's worker process, then apply
                    match_tasks = importlib.import_module(module + ".tasks.match")
                    base = importlib.import_module(module + ".tasks.base")
                    prefs = importlib.import_module(module + ".prefs")
                    task = match_tasks.MatchTask(mode=job.get("mode", "auto"), cache=prefs.cache_dir(bpy.context))
                    data = task.read(bpy.context)
                    work = base.start_job(task, data, prefs.use_process(bpy.context))
                    rec["job_class"] = type(work).__name__
                    work.wait(600)
                    if work.error is not None:
                        raise work.error
                    task.apply(bpy.context, data, work.result)
                    rec["ret"] = ["FINISHED"]
                    bpy.context.scene.nrp.last_matched_fraction = float(
                        np.mean([m.matched_fraction for m in work.result["maps"].values()])
                    )
                else:
                    rec["ret"] = sorted(bpy.ops.nrp.match(mode=job.get("mode", "auto")))
            except RuntimeError as exc:  # the operator's error report
                rec["error"] = str(exc)
            rec["seconds"] = time.perf_counter() - t0
            s = bpy.context.scene.nrp
            rec.update(
                matched_fraction=s.last_matched_fraction, mean_confidence=s.last_mean_confidence, message=s.last_message
            )
            arrays = {}
            for ob in objs:
                for a in ob.data.attributes:
                    if a.name in ATTRIBUTES:
                        key, dtype, width = helpers._ATTR_LAYOUT[a.data_type]
                        buf = np.empty(len(a.data) * width, dtype)
                        a.data.foreach_get(key, buf)
                        arrays[f"{ob.name}/{a.name}"] = buf.reshape(len(a.data), width) if width > 1 else buf
                        rec.setdefault("layout", {})[f"{ob.name}/{a.name}"] = [a.data_type, a.domain]
            np.savez(out / f"{job['name']}.npz", **arrays)
            print(f"{job['name']}: {rec.get('ret', rec.get('error'))} {rec['seconds']:.1f} s", flush=True)

        # the preferences' Clear Cache button empties the cache the runs above filled
        from nrp_core.cache import cache_usage

        folder = importlib.import_module(module + ".prefs").cache_folder(
            bpy.context.preferences.addons[module].preferences
        )
        info["cache_before_clear"] = list(cache_usage(folder))
        info["clear_cache"] = sorted(bpy.ops.nrp.clear_cache())
        info["cache_after_clear"] = list(cache_usage(folder))

        if spec.get("readme"):
            r = spec["readme"]
            rec = info["readme"] = {}
            rdir = out / "readme"
            rdir.mkdir(exist_ok=True)
            helpers.fresh_scene()
            for obname in ("A", "B"):
                d = np.load(r[obname.lower()])
                helpers.add_mesh(obname, d["V"], d["F"])
            bpy.ops.wm.save_as_mainfile(filepath=str(rdir / "scene.blend"))
            helpers.fresh_scene()
            cwd = os.getcwd()
            os.chdir(rdir)
            buf = io.StringIO()
            try:
                with redirect_stdout(buf):
                    exec(compile(r["code"], "README.md", "exec"), {"__name__": "__main__"})
                rec["ok"] = True
            except BaseException:  # noqa: BLE001 - reported to the parent
                rec["ok"] = False
                rec["traceback"] = traceback.format_exc()[-3000:]
            finally:
                os.chdir(cwd)
            rec["stdout"] = buf.getvalue()[-2000:]
            rec["out_blend"] = (rdir / "out.blend").is_file()
            if rec["out_blend"]:
                bpy.ops.wm.open_mainfile(filepath=str(rdir / "out.blend"))
                rec["attributes"] = {
                    n: sorted(a.name for a in bpy.data.objects[n].data.attributes if a.name.startswith("nrp_"))
                    for n in ("A", "B")
                }

        # what the runs above imported, then every bundled package (trimesh is not needed by Match)
        info["imported_by_runs"] = sorted(m for m in BUNDLED if m in sys.modules)
        for m in BUNDLED:
            try:
                importlib.import_module(m)
            except ImportError as exc:
                info.setdefault("import_errors", {})[m] = str(exc)
        info["modules"] = {m: getattr(sys.modules.get(m), "__file__", None) for m in BUNDLED}
        info["versions"] = {m: getattr(sys.modules.get(m), "__version__", None) for m in BUNDLED}
        info["ok"] = True
    except BaseException:  # noqa: BLE001 - written for the parent to read
        info["ok"] = False
        info["traceback"] = traceback.format_exc()[-4000:]
    (out / "info.json").write_text(json.dumps(info, indent=1))
    sys.stdout.flush()
    os._exit(0)  # skip Blender's slow atexit teardown


if __name__ == "__main__":
    if len(sys.argv) != 3:
        raise SystemExit("usage: python -I -S tests/bundled_blender.py SITE SPEC.json")
    _child(sys.argv[1], sys.argv[2])

"""The shipped linux extension zip inside a Blender that has only its own packages,
against `nrp match` on the same FAUST_r pairs.

    .venv/bin/python benchmarks/bench_extension_match.py [--zip dist/nrp-0.1.0-linux_x64.zip] [--wheel-cache DIR]

Builds the linux-x64 zip (``nrp extension build``; or takes ``--zip``), installs it with
Blender's own installer into a fresh bpy process whose ``sys.path`` holds only the bpy
module, numpy and requests' family (``tests/bundled_blender.py``: ``python -I -S`` with a
folder of symlinks), and runs Match (``bpy.ops.nrp.match``, mode auto) there on 20
FAUST_r meshes onto tr_reg_000: tr_reg_001 and every 5th from tr_reg_005 to tr_reg_095
(tr_reg_010 among them). Same-run baseline: ``nrp_core.match.match_shapes`` (what
``nrp match`` calls), mode auto, in this venv (its scipy, libigl, ...), on the same pairs
read from the OFF files, with the very nrp_core the zip ships (its core wheel unpacked
first on ``sys.path`` of a child process), so that a checkout edited during the run
cannot make the two sides differ in code.

Writes benchmarks/results/extension_match.json: machine, versions (inside the Blender
process and here), the zip, per-pair mean geodesic error x 100 per sqrt(target area)
(over the BCICP ground-truth points) for both, the Laplacian each source gets, means,
whether every Match finished, and the ratio of means (extension / nrp match).
Target: all finish, mean within 10% of `nrp match` (ratio <= 1.10). Seconds are recorded
for information only (the two runs share the machine with whatever else runs).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests"))

import numpy as np  # noqa: E402

from nrp_core import datasets  # noqa: E402
from nrp_core import extension_build as eb  # noqa: E402

OUT = REPO / "benchmarks" / "results" / "extension_match.json"
#: The baseline child: ``python -c BASELINE CORE_DIR SPEC.json`` (nrp_core from CORE_DIR, the rest from this venv).
BASELINE = r"""
import json, sys, time
sys.path.insert(0, sys.argv[1])
import numpy as np
import nrp_core
from nrp_core.match import match_shapes
from nrp_core.mesh import load_shape
spec = json.load(open(sys.argv[2]))
target = load_shape(spec["target"])
out = {"nrp_core": nrp_core.__file__, "pairs": {}}
for name, path in spec["sources"].items():
    t = time.perf_counter()
    m = match_shapes(load_shape(path), target, "auto")
    out["pairs"][name] = {"seconds": time.perf_counter() - t, "mode": m.meta["mode"]}
    np.save(spec["out"] + "/" + name + ".npy", np.asarray(m.target, dtype=np.int64))
    print(name, round(time.perf_counter() - t, 1), "s", flush=True)
json.dump(out, open(spec["out"] + "/baseline.json", "w"))
"""


def _core_from_zip(zip_path: Path, dest: Path) -> Path:
    """Unpack the nrp_core wheel inside the extension zip into ``dest``; returns ``dest``."""
    import io
    import zipfile

    with zipfile.ZipFile(zip_path) as z:
        name = next(n for n in z.namelist() if n.startswith("wheels/nrp_core-") and n.endswith(".whl"))
        with zipfile.ZipFile(io.BytesIO(z.read(name))) as w:
            w.extractall(dest)
    return dest


REFERENCE = "tr_reg_000"
SOURCES = ["tr_reg_001"] + [f"tr_reg_{i:03d}" for i in range(5, 100, 5)]  # 20, tr_reg_010 among them


def _portable(value, work: Path):
    """``value`` (a path string, or a list or dict of them) with the run's temporary folder
    written ``<work>`` and this Python's installation prefix ``<python>``."""
    if isinstance(value, list):
        return [_portable(v, work) for v in value]
    if isinstance(value, dict):
        return {k: _portable(v, work) for k, v in value.items()}
    if not isinstance(value, str):
        return value
    return value.replace(str(work), "<work>").replace(sys.base_prefix, "<python>")


def _versions_here() -> dict:
    out = {}
    for mod in ("numpy", "scipy", "igl", "trimesh", "robust_laplacian", "threadpoolctl", "cholespy", "bpy"):
        try:
            m = __import__(mod)
            out[mod] = getattr(m, "__version__", None) or ("%d.%d.%d" % m.app.version if mod == "bpy" else "?")
        except Exception:
            out[mod] = None
    return out


def _git(*args: str) -> str:
    proc = subprocess.run(["git", *args], capture_output=True, text=True, cwd=REPO)
    return proc.stdout.strip() if proc.returncode == 0 else ""


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--zip", default=None, help="an nrp-*-linux_x64.zip to test instead of building one")
    ap.add_argument("--wheel-cache", default=None)
    ap.add_argument(
        "--limit", type=int, default=None, help="only the first N pairs (a quick look; not the acceptance run)"
    )
    args = ap.parse_args()
    data = datasets.find_shared_data("faust_r_5k")
    if data is None:
        raise SystemExit("shared data with faust_r_5k not found: set NRP_DATA_DIR")
    root = data / "faust_r_5k"
    sources = SOURCES[: args.limit] if args.limit else SOURCES
    t_all = time.perf_counter()
    git = {
        "head": _git("rev-parse", "HEAD"),
        "uncommitted_at_start": _git("status", "--porcelain", "--", "nrp_core", "nrp_addon").splitlines(),
    }

    import trimesh
    from bundled_blender import run_in_blender, save_mesh

    from nrp_core.datasets import bcicp_ground_truth
    from nrp_core.evaluate import evaluate_map
    from nrp_core.mesh import load_shape, make_shape
    from nrp_core.spectral.laplacian import resolve_method

    def raw(name):
        m = trimesh.load(root / "off" / f"{name}.off", process=False, maintain_order=True)
        return np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)

    with tempfile.TemporaryDirectory(prefix="nrp-bench-ext-") as tmp:
        tmp = Path(tmp)
        if args.zip:
            zip_path = Path(args.zip)
            build = {"built": False}
        else:
            t = time.perf_counter()
            res = eb.build(tmp / "dist", ["linux-x64"], wheel_cache=args.wheel_cache, log=print)
            zip_path = res.zips["linux-x64"]
            build = {
                "built": True,
                "seconds": round(time.perf_counter() - t, 1),
                "wheels": res.wheels["linux-x64"],
                "skipped": res.skipped["linux-x64"],
            }
        build.update(file=zip_path.name, bytes=zip_path.stat().st_size)
        meshes = tmp / "meshes"
        meshes.mkdir()
        target_npz = save_mesh(meshes / f"{REFERENCE}.npz", *raw(REFERENCE))
        jobs = [
            {"name": s, "source": save_mesh(meshes / f"{s}.npz", *raw(s)), "target": target_npz, "mode": "auto"}
            for s in sources
        ]
        print(f"Match in Blender (bundled packages only) on {len(jobs)} pairs ...", flush=True)
        t = time.perf_counter()
        info = run_in_blender(zip_path, tmp / "blender", jobs, timeout=3600)
        blender_wall = time.perf_counter() - t
        if not info.get("ok"):
            print(info.get("traceback"), info["stderr_tail"][-2000:], file=sys.stderr)
        maps = {}
        for s in sources:
            f = tmp / "blender" / "out" / f"{s}.npz"
            if f.is_file() and "Source/nrp_match" in np.load(f).files:
                maps[s] = np.load(f)["Source/nrp_match"].astype(np.int64)
        from_zip = bool(info.get("modules")) and all(
            p and p.startswith(info["site"])
            for m, p in info["modules"].items()
            if m not in (build.get("skipped") or [])
        )
        for key in ("sys_path_at_start", "modules"):  # recorded without this machine's folders
            info[key] = _portable(info.get(key), tmp)

        print(f"nrp match (match_shapes in this venv, the zip's nrp_core) on {len(sources)} pairs ...", flush=True)
        core = _core_from_zip(zip_path, tmp / "core")
        base_out = tmp / "baseline"
        base_out.mkdir()
        spec = {
            "target": str(root / "off" / f"{REFERENCE}.off"),
            "out": str(base_out),
            "sources": {s: str(root / "off" / f"{s}.off") for s in sources},
        }
        (tmp / "baseline.json").write_text(json.dumps(spec))
        t = time.perf_counter()
        proc = subprocess.run(
            [sys.executable, "-c", BASELINE, str(core), str(tmp / "baseline.json")],
            text=True,
            env={**os.environ, "NRP_CACHE_DIR": str(tmp / "venv-cache")},
        )  # cold, like Blender's
        baseline_wall = time.perf_counter() - t
        if proc.returncode:
            raise SystemExit(f"the baseline run failed (exit {proc.returncode})")
        base = json.loads((base_out / "baseline.json").read_text())
        target = load_shape(root / "off" / f"{REFERENCE}.off")
        rows = []
        for s in sources:
            src = load_shape(root / "off" / f"{s}.off")
            gt = bcicp_ground_truth(root / "corres" / f"{s}.vts", root / "corres" / f"{REFERENCE}.vts", src.n_original)
            bm, dt = np.load(base_out / f"{s}.npy"), base["pairs"][s]["seconds"]
            rec = {
                "source": s,
                "target": REFERENCE,
                "laplacian": resolve_method(make_shape(*raw(s))),
                "nrp_match": {
                    "error_x100": 100 * evaluate_map(bm, gt, target)["mean_error"],
                    "mode": base["pairs"][s]["mode"],
                    "seconds": round(dt, 2),
                },
            }
            job = info.get("jobs", {}).get(s, {})
            ext = {
                "finished": job.get("ret") == ["FINISHED"],
                "seconds": round(job.get("seconds", float("nan")), 2),
                "matched_fraction": job.get("matched_fraction"),
                "error": job.get("error"),
            }
            if s in maps and ext["finished"]:
                ext["error_x100"] = 100 * evaluate_map(maps[s], gt, target)["mean_error"]
            rec["extension"] = ext
            rows.append(rec)
            print(
                f"{s}: extension {ext.get('error_x100', float('nan')):.2f} ({ext['seconds']} s), "
                f"nrp match {rec['nrp_match']['error_x100']:.2f} ({dt:.1f} s), {rec['laplacian']}",
                flush=True,
            )

    finished = [r for r in rows if "error_x100" in r["extension"]]
    all_finished = len(finished) == len(rows)
    ext_mean = statistics.fmean(r["extension"]["error_x100"] for r in finished) if finished else None
    nrp_mean = statistics.fmean(r["nrp_match"]["error_x100"] for r in rows)
    ratio = ext_mean / nrp_mean if ext_mean is not None else None
    summary = {
        "n_pairs": len(rows),
        "all_finished": all_finished,
        "n_finished": len(finished),
        "n_tufted": sum(r["laplacian"] == "tufted" for r in rows),
        "mean_extension_x100": ext_mean,
        "mean_nrp_match_x100": nrp_mean,
        "ratio_of_means": ratio,
        "median_extension_x100": statistics.median(r["extension"]["error_x100"] for r in finished)
        if finished
        else None,
        "median_nrp_match_x100": statistics.median(r["nrp_match"]["error_x100"] for r in rows),
        "max_abs_pair_difference_x100": max(
            (abs(r["extension"]["error_x100"] - r["nrp_match"]["error_x100"]) for r in finished), default=None
        ),
        "median_seconds_extension": statistics.median(r["extension"]["seconds"] for r in finished)
        if finished
        else None,
        "median_seconds_nrp_match": statistics.median(r["nrp_match"]["seconds"] for r in rows),
        "modules_from_zip": from_zip,
        "target": "all finish; mean within 10% of nrp match (ratio_of_means <= 1.10)",
        "met": bool(all_finished and ratio is not None and ratio <= 1.10 and from_zip),
    }
    res = {
        "benchmark": "extension_match",
        "summary": summary,
        "pairs": rows,
        "zip": build,
        "blender_process": {
            "returncode": info.get("returncode"),
            "ok": info.get("ok"),
            "module": info.get("module"),
            "check": info.get("check"),
            "sys_path_at_start": info.get("sys_path_at_start"),
            "modules": info.get("modules"),
            "install_seconds": info.get("install_seconds"),
            "wall_s": round(blender_wall, 1),
            "traceback": info.get("traceback"),
        },
        "baseline_process": {"nrp_core": base["nrp_core"], "wall_s": round(baseline_wall, 1)},
        "machine": {
            "platform": platform.platform(),
            "python": platform.python_version(),
            "cpu_count": os.cpu_count(),
            "load_average_at_end": os.getloadavg(),
        },
        "versions": {
            "blender_process": {**(info.get("versions") or {}), "numpy": info.get("numpy"), "bpy": info.get("bpy")},
            "venv": _versions_here(),
        },
        "git": git,
        "wall_s": round(time.perf_counter() - t_all, 1),
        "command": " ".join(sys.argv),
    }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    tmp_out = OUT.with_suffix(".json.tmp")
    tmp_out.write_text(json.dumps(res, indent=1))
    tmp_out.replace(OUT)
    print(json.dumps(summary, indent=1))
    return 0 if summary["met"] else 1


if __name__ == "__main__":
    raise SystemExit(main())

"""Build all four extension zips; record their sizes, wheels and build times.

    .venv/bin/python benchmarks/bench_extension_build.py [--repeats 3] [--wheel-cache DIR]

Writes benchmarks/results/extension_build.json. The first build downloads the wheels
(PyPI or its mirror; without network the script exits 0 with a 'skipped' record);
the timed repeats then use the wheel cache. Same-run baseline: Blender's own tool
building the bare add-on (no wheels) for the same four platforms; ratio = full
build time / baseline time. Sizes are compared with the sum of the bundled wheels
(wheels are stored uncompressed, so the ratio is close to 1).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
import zipfile
from importlib.metadata import version
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from nrp_core import extension_build as eb  # noqa: E402
from nrp_core.errors import NRPInputError  # noqa: E402

OUT = Path(__file__).resolve().parent / "results" / "extension_build.json"


def _bare_build(tool: Path, platforms: list[str]) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        stage = Path(tmp) / "nrp"
        stage.mkdir()
        eb.stage_source(stage)
        (stage / "blender_manifest.toml").write_text(eb.manifest_text(platforms, []).replace("wheels = [\n]", ""))
        (Path(tmp) / "out").mkdir()
        t = time.perf_counter()
        proc = eb._run_tool(
            tool, ["build", "--source-dir", str(stage), "--output-dir", str(Path(tmp) / "out"), "--split-platforms"]
        )
        dt = time.perf_counter() - t
        if proc.returncode:
            raise RuntimeError(proc.stdout + proc.stderr)
        return dt


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--wheel-cache", default=None)
    args = ap.parse_args()
    machine = {"platform": platform.platform(), "python": platform.python_version(), "cpu_count": os.cpu_count()}
    versions = {p: version(p) for p in ("numpy", "scipy", "bpy") if _has(p)}
    platforms = list(eb.PLATFORMS)
    tool = eb.find_blender_ext()
    cache = Path(args.wheel_cache) if args.wheel_cache else eb.default_wheel_cache()
    with tempfile.TemporaryDirectory() as tmp:
        cached_before = len(list(cache.rglob("*.whl"))) if cache.is_dir() else 0
        try:
            t = time.perf_counter()
            first = eb.build(Path(tmp) / "first", platforms, wheel_cache=cache, log=print)
            first_s = time.perf_counter() - t
        except NRPInputError as exc:
            if "could not download" not in str(exc):
                raise
            OUT.parent.mkdir(parents=True, exist_ok=True)
            OUT.write_text(json.dumps({"skipped": f"no network: {exc}", "machine": machine}, indent=1))
            print("skipped: no network")
            return 0
        times, base = [], []
        for i in range(args.repeats):
            t = time.perf_counter()
            eb.build(Path(tmp) / f"r{i}", platforms, wheel_cache=cache)
            times.append(time.perf_counter() - t)
            base.append(_bare_build(tool, platforms))
        zips = {}
        for plat, z in first.zips.items():
            with zipfile.ZipFile(z) as zf:
                wheel_bytes = sum(i.file_size for i in zf.infolist() if i.filename.endswith(".whl"))
            zips[plat] = {
                "file": z.name,
                "bytes": first.sizes[plat],
                "MB": round(first.sizes[plat] / 1e6, 1),
                "wheels": first.wheels[plat],
                "wheel_bytes": wheel_bytes,
                "size_over_wheels": round(first.sizes[plat] / wheel_bytes, 3),
                "validated": first.validated[plat],
            }
    res = {
        "benchmark": "extension_build",
        "machine": machine,
        "versions": versions,
        "repeats": args.repeats,
        "zips": zips,
        "first_build_s": round(first_s, 2),
        "first_build_downloaded": cached_before < 1 + 2 * len(platforms),
        "build_median_s": round(statistics.median(times), 3),
        "baseline": "Blender's blender_ext.py build of the bare add-on (no wheels), same 4 platforms",
        "baseline_median_s": round(statistics.median(base), 3),
        "ratio": round(statistics.median(times) / statistics.median(base), 2),
    }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(res, indent=1))
    print(json.dumps({k: v for k, v in res.items() if k != "zips"}, indent=1))
    for z in zips.values():
        print(f"{z['file']}: {z['MB']} MB")
    return 0


def _has(p: str) -> bool:
    try:
        version(p)
        return True
    except Exception:
        return False


if __name__ == "__main__":
    raise SystemExit(main())

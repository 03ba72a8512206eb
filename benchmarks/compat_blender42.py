"""Does nrp_core run on Blender 4.2's stack (numpy 1.24.4) with the bundled wheels?

    .venv/bin/python benchmarks/compat_blender42.py

Makes a throw-away venv with numpy 1.24.4 (what Blender 4.2/4.3 ship) plus exactly
the wheels the extension bundles (scipy 1.15.3, libigl 2.6.3, trimesh 5.2.4), then
matches two sample creature poses in every mode with this checkout's nrp_core, and
does the same in the current venv as the same-run baseline. Writes
benchmarks/results/compat_blender42.json (ok/failure per mode, seconds, and the
time ratio to the baseline). Needs PyPI or its mirror for the venv.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from nrp_core.extension_build import PLATFORM_WHEELS, PURE_WHEELS  # noqa: E402

OUT = REPO / "benchmarks" / "results" / "compat_blender42.json"
PROBE = r"""
import json, sys, time
sys.path.insert(0, sys.argv[1])
import numpy, scipy
from nrp_core.mesh import load_shape
from nrp_core.match import match_shapes
d = sys.argv[1] + "/sample_scenes/data/creature/"
a, b = load_shape(d + "Creature_pose1.ply"), load_shape(d + "Creature_pose0.ply")
p = load_shape(d + "Creature_pose1_partial_cut.ply")
res = {"numpy": numpy.__version__, "scipy": scipy.__version__, "modes": {}}
for mode, (s, t) in {"full": (a, b), "auto": (a, b), "partial": (p, b)}.items():
    t0 = time.perf_counter()
    try:
        m = match_shapes(s, t, mode=mode)
        res["modes"][mode] = {"ok": True, "matched_fraction": m.matched_fraction, "seconds": time.perf_counter() - t0}
    except Exception as e:
        res["modes"][mode] = {"ok": False, "error": f"{type(e).__name__}: {e}"[:300]}
print("RESULT " + json.dumps(res))
"""


def _probe(python: str, cache: str) -> dict:
    proc = subprocess.run(
        [python, "-c", PROBE, str(REPO)],
        capture_output=True,
        text=True,
        timeout=1800,
        env={**os.environ, "NRP_CACHE_DIR": cache},
    )
    line = next((ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")), None)
    if line is None:
        return {"error": (proc.stderr or proc.stdout)[-1500:]}
    return json.loads(line[len("RESULT ") :])


def main() -> int:
    pins = ["numpy==1.24.4"] + [r for _, r in PLATFORM_WHEELS + PURE_WHEELS]
    with tempfile.TemporaryDirectory() as tmp:
        venv = Path(tmp) / "venv"
        subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
        py = str(venv / "bin" / "python")
        # install with this interpreter's pip into the new environment's site-packages
        site = subprocess.run(
            [py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        inst = subprocess.run(
            [sys.executable, "-m", "pip", "install", "-q", "--only-binary=:all:", "--target", site, *pins],
            capture_output=True,
            text=True,
        )
        if inst.returncode:
            OUT.write_text(json.dumps({"skipped": f"could not install {pins}: {inst.stderr[-500:]}"}, indent=1))
            print("skipped: cannot install the pinned stack")
            return 0
        blender42 = _probe(py, str(Path(tmp) / "c1"))
        baseline = _probe(sys.executable, str(Path(tmp) / "c2"))
    ratio = {}
    for mode, r in blender42.get("modes", {}).items():
        b = baseline.get("modes", {}).get(mode, {})
        if r.get("ok") and b.get("ok"):
            ratio[mode] = round(r["seconds"] / b["seconds"], 2)
    res = {
        "benchmark": "compat_blender42",
        "pins": pins,
        "machine": {"platform": platform.platform(), "cpu_count": os.cpu_count(), "python": platform.python_version()},
        "blender42_stack": blender42,
        "baseline_current_venv": baseline,
        "time_ratio": ratio,
    }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(res, indent=1))
    print(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

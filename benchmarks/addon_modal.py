"""The add-on's interactive Match path, measured: progress gaps, Esc latency, main-thread hitches.

    .venv/bin/python benchmarks/addon_modal.py [--sizes 5k 80k] [--modes process thread] [--cancel-at 3 20 60]

Blender's modal operator cannot run under the ``bpy`` module (it has no window), so this
drives the same pieces in the same order as ``_JobOperator.invoke`` / ``modal`` / ``_finish``
(nrp_addon/ops.py) in a real bpy scene: the task is made on the main thread (meshes read),
``task.start_job`` runs the computation in a worker process (the add-on's default) or, as
the same-run baseline, a worker thread, and the main thread polls ``job.status`` as the
modal timer would, then runs ``task.apply``.

Measured per size (FAUST_r ``tr_reg_010 -> tr_reg_000``; "80k" is that pair subdivided twice
with midpoint subdivision, ``nrp_core.mesh.subdivide``):

- ``max_progress_gap_s``: the longest time between two changes of the job's (fraction,
  message) during a whole match (target: at most 2 s);
- ``max_hitch_s``: the longest the main thread could not run: the main thread sleeps 5 ms
  at a time and records how late it wakes (the worker holding the GIL, or CPU starvation),
  plus the main-thread steps themselves (reading the meshes, applying the result);
  target below 0.2 s;
- ``ratio_over_cli``: the whole Match (reading, the job, writing the attributes) against
  one ``nrp match`` child process on the same pair written as PLY files (target at most 1.2);
- ``esc_latency_s``: for each ``--cancel-at`` time (seconds after the start; a fresh cache
  each run, so the cancel lands in the stage a cold run is in then), the time from
  ``job.cancel()`` to the job having stopped, and whether the scene is unchanged after it
  (target: within 2 s, unchanged).

Writes ``benchmarks/results/addon_modal.json``. Run it alone on the machine: the hitch
figures are CPU-scheduling figures too.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from importlib.metadata import version
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests"))

import bpy  # noqa: E402
import numpy as np  # noqa: E402
from blender_helpers import add_mesh, fresh_scene, scene_fingerprint, select  # noqa: E402

from benchmarks.child_memory import high_water_gb  # noqa: E402
from nrp_addon.tasks.base import start_job  # noqa: E402
from nrp_addon.tasks.core_call import CacheChoice  # noqa: E402
from nrp_addon.tasks.match import MatchTask  # noqa: E402
from nrp_core import datasets  # noqa: E402
from nrp_core.mesh import load_shape  # noqa: E402

OUT = REPO / "benchmarks" / "results" / "addon_modal.json"
PAIR = ("tr_reg_010", "tr_reg_000")
POLL = 0.005  # main-thread sleep between wake-ups, s
TIMER = 0.1  # the modal operator's timer interval, s


def pair_meshes(size: str):
    """``[(name, V, F), (name, V, F)]`` of the FAUST_r pair, subdivided for ``80k``."""
    from nrp_core.mesh.subdivide import subdivided

    root = datasets.find_shared_data()
    if root is None:
        raise SystemExit("the shared data (faust_r_5k) was not found. Fix: set NRP_DATA_DIR to the data folder.")
    out = []
    for name in PAIR:
        s = load_shape(Path(root) / "faust_r_5k" / "off" / f"{name}.off")
        V, F = np.asarray(s.vertices, np.float64), np.asarray(s.faces, np.int64)
        if size == "80k":
            V, F = subdivided(V, F, 2)
        out.append((name, np.asarray(V), np.asarray(F)))
    return out


def cli_seconds(meshes, work: Path) -> float:
    """Seconds of one ``nrp match SOURCE TARGET --mode full`` child process on the same pair
    (binary PLY files, cold cache): the same-run baseline of the add-on's whole Match."""
    import subprocess

    import trimesh

    paths = []
    for name, V, F in meshes:
        paths.append(work / f"{name}.ply")
        trimesh.Trimesh(V, F, process=False).export(paths[-1])
    exe = Path(sys.executable).parent / "nrp"
    cmd = (
        [str(exe)]
        if exe.is_file()
        else [sys.executable, "-c", "from nrp_core.cli import main; raise SystemExit(main())"]
    )
    env = dict(os.environ, NRP_CACHE_DIR=str(work / "cache"))
    t0 = time.perf_counter()
    subprocess.run(
        [*cmd, "match", str(paths[0]), str(paths[1]), "-o", str(work / "m.npz"), "--mode", "full"],
        env=env,
        check=True,
        capture_output=True,
    )
    return time.perf_counter() - t0


def build_scene(meshes):
    fresh_scene()
    obs = [add_mesh(name, V, F) for name, V, F in meshes]
    select(obs, active=obs[1])  # the reference (tr_reg_000) is active
    return obs


def drive(cache_dir: str, use_process: bool, cancel_at: float | None = None) -> dict:
    """One interactive Match as the modal operator runs it; see the module docstring."""
    return drive_task(MatchTask(mode="full", cache=CacheChoice(cache_dir)), use_process, cancel_at)


def drive_task(task, use_process: bool, cancel_at: float | None = None) -> dict:
    """One add-on task (Match, a transfer, ...) run as the modal operator runs it: read on the
    main thread, computed in a worker process or thread, polled, applied (module docstring)."""
    ctx = bpy.context
    before = scene_fingerprint()
    steps: dict[str, float] = {}
    t = time.perf_counter()
    data = task.read(ctx)
    steps["read"] = time.perf_counter() - t
    job = start_job(task, data, use_process)
    t0 = time.perf_counter()
    last_status, last_change, max_gap, max_late = job.status, t0, 0.0, 0.0
    next_timer = t0 + TIMER
    timeline = []
    cancelled_at = None
    worker = getattr(job, "_process", None)  # the worker process, when the job runs in one
    worker_peak = 0.0
    while not job.done:
        t_sleep = time.perf_counter()
        time.sleep(POLL)
        now = time.perf_counter()
        if worker is not None:  # its own high-water mark, sampled every poll
            worker_peak = max(worker_peak, high_water_gb(worker.pid) or 0.0)
        max_late = max(max_late, now - t_sleep - POLL)
        if now >= next_timer:  # the modal timer: read the status for the bar and the status line
            next_timer = now + TIMER
            status = job.status
            if status != last_status:
                max_gap = max(max_gap, now - last_change)
                timeline.append((round(now - t0, 2), round(status[0], 4), status[1]))
                last_status, last_change = status, now
        if cancel_at is not None and cancelled_at is None and now - t0 >= cancel_at:
            job.cancel()
            cancelled_at = now
    t_done = time.perf_counter()
    out = {"seconds": t_done - t0, "max_wake_lateness_s": max_late, "steps_s": steps}
    if worker is not None:
        out["worker_peak_GB"] = worker_peak
    if cancel_at is not None:
        out.update(
            cancel_at_s=cancel_at,
            stage_at_cancel=last_status[1],
            esc_latency_s=(t_done - cancelled_at) if cancelled_at else None,
            stopped_by_cancel=type(job.error).__name__ == "NRPCancelled",
            scene_unchanged=scene_fingerprint() == before,
        )
        return out
    if job.error is not None:
        raise job.error
    max_gap = max(max_gap, t_done - last_change)
    t = time.perf_counter()
    task.apply(ctx, data, job.result)
    steps["apply"] = time.perf_counter() - t
    out.update(
        max_progress_gap_s=max_gap,
        max_hitch_s=max(max_late, *steps.values()),
        progress_updates=len(timeline),
        timeline=timeline,
    )
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", nargs="+", default=["5k", "80k"], choices=["5k", "80k"])
    ap.add_argument(
        "--cancel-at",
        nargs="+",
        type=float,
        default=None,
        help="seconds after the start to press Esc (default 5k: 1 3 6; 80k: 3 8 15)",
    )
    ap.add_argument(
        "--modes",
        nargs="+",
        default=["process", "thread"],
        choices=["process", "thread"],
        help="where the job computes: the add-on's worker process (default) and, as the same-run "
        "baseline, a worker thread (the add-on before the process, or with the preference off)",
    )
    ap.add_argument("-o", "--output", default=str(OUT))
    args = ap.parse_args(argv)
    result = {
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "python": platform.python_version()},
        "versions": {p: version(p) for p in ("numpy", "scipy", "bpy")},
        "targets": {"max_progress_gap_s": 2.0, "esc_latency_s": 2.0, "max_hitch_s": 0.2},
        "sizes": {},
    }
    for size in args.sizes:
        meshes = pair_meshes(size)
        per_mode = {}
        for mode in args.modes:
            proc = mode == "process"
            build_scene(meshes)
            with tempfile.TemporaryDirectory() as cache:
                run = drive(cache, proc)
            print(
                f"{size} {mode}: {run['seconds']:.1f} s, longest progress gap {run['max_progress_gap_s']:.2f} s, "
                f"longest hitch {run['max_hitch_s']:.3f} s (read {run['steps_s']['read']:.3f}, "
                f"apply {run['steps_s']['apply']:.3f})",
                flush=True,
            )
            build_scene(meshes)
            cancels = []
            for at in args.cancel_at or ([1, 3, 6] if size == "5k" else [3, 8, 15]):
                with tempfile.TemporaryDirectory() as cache:
                    c = drive(cache, proc, cancel_at=at)
                cancels.append(c)
                latency = "-" if c["esc_latency_s"] is None else f"{c['esc_latency_s']:.2f} s"  # done before Esc
                print(
                    f"  Esc at {at:g} s ({c['stage_at_cancel']}): stopped after {latency}, "
                    f"by the cancel: {c['stopped_by_cancel']}, scene unchanged: {c['scene_unchanged']}",
                    flush=True,
                )
            per_mode[mode] = {
                "match": run,
                "cancels": cancels,
                "max_esc_latency_s": max((c["esc_latency_s"] or 0.0) for c in cancels),
                "all_unchanged_after_cancel": all(c["scene_unchanged"] for c in cancels),
            }
        with tempfile.TemporaryDirectory() as work:
            cli = cli_seconds(meshes, Path(work))
        for run in per_mode.values():  # the whole Match: reading, the job, writing the attributes
            whole = run["match"]["seconds"] + sum(run["match"]["steps_s"].values())
            run["whole_match_s"] = whole
            run["ratio_over_cli"] = whole / cli
        print(f"{size} nrp match (same pair, CLI): {cli:.1f} s", flush=True)
        result["sizes"][size] = {"vertices": [len(V) for _, V, _ in meshes], "cli_match_s": cli, **per_mode}
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)
    Path(args.output).write_text(json.dumps(result, indent=1))
    print("wrote", args.output)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Run a list of :class:`Job` s into an output folder: skip finished ones, run the rest, report.

:func:`run_batch` is the whole batch: it keys every job by the content of its inputs,
reuses every finished result whose key matches, turns invalid manifest lines into error
rows without running them, sends the rest to an executor (local processes or Dask), writes
each result as it arrives (map file or error record, atomically) and finally rewrites
``summary.csv`` in manifest order. A rerun of the same command therefore does only the
missing and failed jobs.

Per-shape work (the Laplace-Beltrami eigenbasis, the matcher's dominant per-shape cost) is
shared across jobs and workers through the content-keyed disk cache
(:class:`nrp_core.cache.DiskCache`); ``cache_dir`` points every worker at the same folder.
"""

from __future__ import annotations

import os
import sys
import time
from typing import Any, Callable, TextIO

from nrp_core.batch.executors import DaskExecutor, LocalExecutor
from nrp_core.batch.manifest import Job, assign_keys, check_job_inputs
from nrp_core.batch.progress import ProgressBar
from nrp_core.batch.store import OutputDir
from nrp_core.batch.worker import run_job, set_worker_threads
from nrp_core.errors import NRPInputError

#: How often (seconds) summary.csv is rewritten while the batch runs.
SUMMARY_EVERY_S = 10.0


def default_workers() -> int:
    return max(1, os.cpu_count() or 1)


def make_executor(
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    cache_dir: str | None = None,
    threads_per_worker: int | None = None,
    max_attempts: int = 3,
):
    """A :class:`DaskExecutor` when ``scheduler`` is given, else a :class:`LocalExecutor`.

    Local workers get ``threads_per_worker`` BLAS threads (default: cores / workers, at
    least 1) so that N workers do not oversubscribe the machine. Counts below 1 are one
    :class:`NRPInputError`.
    """
    for name, value in (
        ("--workers", workers),
        ("--threads-per-worker", threads_per_worker),
        ("--max-attempts", max_attempts),
    ):
        if value is not None and int(value) < 1:
            raise NRPInputError(f"{name} must be at least 1, got {value}. Fix: pass e.g. {name} 1.")
    if scheduler:
        return DaskExecutor(scheduler)
    n = int(workers or default_workers())
    threads = threads_per_worker or max(1, (os.cpu_count() or 1) // max(n, 1))
    return LocalExecutor(n, max_attempts=max_attempts, initializer=set_worker_threads, initargs=(threads, os.getpid()))


def run_batch(
    jobs: list[Job],
    out_dir: str | os.PathLike,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    cache_dir: str | os.PathLike | None = None,
    threads_per_worker: int | None = None,
    max_attempts: int = 3,
    progress: bool = True,
    stream: TextIO | None = None,
    executor: Any = None,
    task: Callable[..., dict] = run_job,
) -> dict[str, Any]:
    """Run ``jobs`` into ``out_dir`` (see the module docstring); returns the final report.

    Report keys: ``jobs``, ``ok``, ``reused`` (finished in an earlier run), ``ran``
    (finished now), ``errors``, ``not_run``, ``elapsed_s``, ``jobs_per_min`` (jobs run
    now per minute of wall time), ``executor``, ``summary`` (path), ``error_rows``
    (first 20 ``(job_id, message)``). ``executor``/``task`` replace the defaults (tests).
    """
    if not jobs:
        raise NRPInputError("the batch has no jobs. Fix: list source,target pairs in the manifest or pass --folder.")
    stream = stream or sys.stderr
    cache = str(cache_dir) if cache_dir else None
    t0 = time.perf_counter()
    own_executor = executor is None
    if executor is None:  # before the output folder: bad workers or an unreachable scheduler leave nothing behind
        executor = make_executor(
            workers=workers,
            scheduler=scheduler,
            cache_dir=cache,
            threads_per_worker=threads_per_worker,
            max_attempts=max_attempts,
        )
    out = OutputDir(out_dir)
    try:
        out.open()
    except BaseException:
        if own_executor and hasattr(executor, "close"):
            executor.close()
        raise
    rows: dict[str, dict[str, Any]] = {}
    ran = 0
    try:
        check_job_inputs(jobs)  # FIFOs, devices, folders, missing files: error rows, never opened
        assign_keys(jobs)
        by_id = {j.job_id: j for j in jobs}
        pending: list[Job] = []
        for job in jobs:
            done = out.finished(job)
            if done is not None:
                rows[job.job_id] = out.row(job, done, reused=True)
            elif job.problem:
                out.write_error(job, {"status": "error", "message": job.problem, "attempts": 0})
                rows[job.job_id] = out.row(job, None, reused=False)
            else:
                pending.append(job)
        n_invalid = sum(1 for r in rows.values() if r["status"] == "error")
        bar = ProgressBar(len(jobs), skipped=len(rows) - n_invalid, invalid=n_invalid, stream=stream, enabled=progress)
        desc = "nothing to run"
        if pending:
            desc = executor.description
            if progress:
                stream.write(
                    f"nrp batch: {len(pending)} job(s) to run on {desc}; {bar.skipped} finished earlier, "
                    f"{n_invalid} invalid manifest line(s)\n"
                )
                stream.flush()
            bar.draw(force=True)
            last_summary = time.perf_counter()
            tasks = {j.job_id: (j.to_dict(), cache) for j in pending}
            for tid, res in executor.run(tasks, task):
                job = by_id[tid]
                info = {
                    "attempts": res.get("attempts", 1),
                    "load_s": res.get("load_s", 0.0),
                    "match_s": res.get("match_s", 0.0),
                    "worker": res.get("worker", ""),
                }
                info["total_s"] = float(info["load_s"] or 0.0) + float(info["match_s"] or 0.0)
                if res.get("status") == "ok" and res.get("map") is not None:
                    m = res["map"]
                    out.write_result(job, m, {**info, "message": res.get("message", "")})  # "repaired: ..." or ""
                    rows[tid] = out.row(job, m, reused=False)
                    bar.update(True)
                else:
                    out.write_error(
                        job, {**info, "status": "error", "message": res.get("message") or "unknown failure"}
                    )
                    rows[tid] = out.row(job, None, reused=False)
                    bar.update(False)
                ran += 1
                if time.perf_counter() - last_summary >= SUMMARY_EVERY_S:
                    out.write_summary(_ordered_rows(jobs, rows, out))
                    last_summary = time.perf_counter()
    finally:
        try:
            _add_rows_saved_unrecorded(jobs, rows, out)
            summary = out.write_summary(_ordered_rows(jobs, rows, out))
        finally:
            if own_executor and hasattr(executor, "close"):
                executor.close()
            out.close()
    elapsed = time.perf_counter() - t0
    final = [rows.get(j.job_id) or {} for j in jobs]
    ok = sum(1 for r in final if r.get("status") == "ok")
    reused = sum(1 for r in final if r.get("status") == "ok" and r.get("reused"))
    errs = [(r["job_id"], r.get("message", "")) for r in final if r.get("status") == "error"]
    return {
        "jobs": len(jobs),
        "ok": ok,
        "reused": reused,
        "ran": ran,
        "errors": len(errs),
        "not_run": len(jobs) - ok - len(errs),
        "elapsed_s": round(elapsed, 3),
        "jobs_per_min": round(60.0 * ran / elapsed, 3) if elapsed > 0 else 0.0,
        "executor": desc,
        "summary": str(summary),
        "output": str(out.root),
        "error_rows": errs[:20],
    }


def _add_rows_saved_unrecorded(jobs: list[Job], rows: dict[str, dict[str, Any]], out: OutputDir) -> None:
    """Add a row for each job whose map was saved but not yet recorded when the run stopped
    (a signal between the save and the bookkeeping), so the summary agrees with the files."""
    for job in jobs:
        if job.job_id not in rows and not job.problem:
            done = out.finished(job)
            if done is not None:
                rows[job.job_id] = out.row(job, done, reused=False)


def _ordered_rows(jobs: list[Job], rows: dict[str, dict[str, Any]], out: OutputDir) -> list[dict[str, Any]]:
    return [rows.get(j.job_id) or out.row(j, None, reused=False) for j in jobs]


def format_report(rep: dict[str, Any]) -> str:
    """The human-readable final report (several lines)."""
    lines = [
        f"nrp batch: {rep['ok']}/{rep['jobs']} finished ({rep['reused']} from earlier runs, {rep['ran']} run now), "
        f"{rep['errors']} error(s), {rep['not_run']} not run; {rep['elapsed_s']:.1f} s, "
        f"{rep['jobs_per_min']:.2f} jobs/min on {rep['executor']}",
        f"  summary: {rep['summary']}",
    ]
    for job_id, msg in rep["error_rows"]:
        lines.append(f"  error {job_id}: {msg}")
    if rep["errors"] > len(rep["error_rows"]):
        lines.append(f"  ... and {rep['errors'] - len(rep['error_rows'])} more (see summary.csv)")
    return "\n".join(lines)

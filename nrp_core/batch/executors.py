"""Where jobs run: local worker processes (default) or an existing Dask cluster.

Both executors expose ``run(tasks, fn) -> iterator of (task_id, result)`` where ``tasks``
maps an id to the picklable argument tuple of ``fn``; results arrive as they finish.
No scheduling logic of our own beyond submission: :class:`LocalExecutor` wraps
:class:`concurrent.futures.ProcessPoolExecutor`, :class:`DaskExecutor` a
``dask.distributed.Client``.

Dead workers. Locally, a worker process that dies (killed, out of memory, a crash in
native code) breaks the pool; the executor starts a fresh pool and runs the jobs that
were in flight again, each *alone* (nothing else in flight), so the job that kills its
worker is identified and every other job finishes. A job whose worker died
``max_attempts`` times comes back as an error result. On Dask, the scheduler itself
reschedules the tasks of a lost worker on other workers
(``distributed.scheduler.allowed-failures``) and reports ``KilledWorker`` after that,
which becomes an error result too.
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Callable, Iterator

from nrp_core.errors import NRPInputError

Task = tuple  # argument tuple of the task function


def died_result(attempts: int, detail: str) -> dict[str, Any]:
    return {
        "status": "error",
        "attempts": attempts,
        "load_s": 0.0,
        "match_s": 0.0,
        "worker": "",
        "message": (
            f"the worker process died {attempts} time(s) while running this job ({detail}); most likely "
            "out of memory or a crash in native code. Fix: check the meshes (nrp info), run fewer "
            "workers, or decimate the meshes."
        ),
    }


class LocalExecutor:
    """``workers`` local processes (spawned, so the same on Linux, macOS and Windows).

    ``initializer(*initargs)`` runs once in each worker (e.g. thread caps). At most
    ``workers`` jobs are submitted at a time, so the jobs in flight are known when a
    worker dies.
    """

    def __init__(
        self, workers: int, *, max_attempts: int = 3, initializer: Callable | None = None, initargs: tuple = ()
    ):
        if workers < 1:
            raise NRPInputError(
                f"--workers must be at least 1, got {workers}. Fix: pass e.g. --workers {os.cpu_count() or 1}."
            )
        self.workers = int(workers)
        self.max_attempts = max(1, int(max_attempts))
        self.initializer = initializer
        self.initargs = initargs
        self.description = f"{self.workers} local worker process(es)"

    def _pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(
            self.workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=self.initializer,
            initargs=self.initargs,
        )

    def run(self, tasks: dict[str, Task], fn: Callable[..., dict]) -> Iterator[tuple[str, dict]]:
        queue = list(tasks)  # ids still to submit, in order
        queue.reverse()  # pop() from the end = manifest order
        suspects: list[str] = []  # ids in flight when a worker died: rerun one at a time
        attempts = {tid: 0 for tid in tasks}
        pool = self._pool()
        running: dict[Any, str] = {}
        finished = False
        suspect_running = False  # True while a suspect is in flight: then nothing else is submitted

        def submit(tid: str) -> bool:
            """Submit ``tid``; False if the pool is already broken (a worker died since the last wait)."""
            try:
                fut = pool.submit(fn, *tasks[tid])
            except BrokenProcessPool:
                return False
            attempts[tid] += 1
            running[fut] = tid
            return True

        try:
            while queue or suspects or running:
                broken = False
                # fill: a suspect only alone, so an innocent job is never again in flight beside a
                # crasher; the others up to the worker count
                if suspects and not running:
                    if submit(suspects[0]):
                        suspects.pop(0)
                        suspect_running = True
                    else:
                        broken = True
                while not broken and not suspect_running and not suspects and queue and len(running) < self.workers:
                    if submit(queue[-1]):
                        queue.pop()
                    else:
                        broken = True
                if running:
                    done, _ = wait(list(running), return_when=FIRST_COMPLETED)
                    suspect_running = False  # a suspect runs alone, so it is done (or broken) now
                    for fut in done:
                        tid = running.pop(fut)
                        try:
                            res = fut.result()
                        except BrokenProcessPool:
                            broken = True
                            running[fut] = tid  # handled below with the others in flight
                            continue
                        except Exception as exc:  # e.g. a result that cannot be sent back
                            res = {
                                "status": "error",
                                "load_s": 0.0,
                                "match_s": 0.0,
                                "worker": "",
                                "message": f"the worker could not return this job's result ({type(exc).__name__}: "
                                f"{exc}). Fix: rerun with --workers 1 and report it.",
                            }
                        res = dict(res)
                        res["attempts"] = attempts[tid]
                        yield tid, res
                if broken:
                    lost = list(running.values())
                    running.clear()
                    pool.shutdown(wait=False, cancel_futures=True)
                    pool = self._pool()
                    for tid in lost:
                        if attempts[tid] >= self.max_attempts:
                            yield tid, died_result(attempts[tid], "local worker process")
                        elif tid not in suspects:
                            suspects.append(tid)
            finished = True
        finally:  # interrupted: do not wait for the jobs in flight
            if not finished:  # SIGTERM reaches only this process: stop the workers' jobs too
                for proc in list((getattr(pool, "_processes", None) or {}).values()):
                    proc.terminate()
            pool.shutdown(wait=finished, cancel_futures=True)


class DaskExecutor:
    """Jobs on an existing Dask distributed cluster at ``address`` (e.g. ``tcp://host:8786``).

    Needs the optional extra ``nrp[cluster]`` (``dask[distributed]``) here and nrp_core
    installed on the workers; the workers must see the input meshes at the same paths.
    """

    def __init__(self, address: str, *, timeout: float = 30.0):
        try:
            from distributed import Client
        except ImportError:
            raise NRPInputError(
                "--scheduler needs dask.distributed, which is not installed. "
                "Fix: pip install 'nrp[cluster]' (or dask[distributed])."
            ) from None
        try:
            self.client = Client(address, timeout=timeout, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise NRPInputError(
                f"cannot reach the Dask scheduler at '{address}' ({type(exc).__name__}: {exc}). "
                "Fix: check the address (tcp://HOST:PORT) and that the scheduler is running."
            ) from None
        n = len(self.client.scheduler_info().get("workers", {}))
        self.description = f"Dask cluster {address} ({n} worker(s) now)"

    def run(self, tasks: dict[str, Task], fn: Callable[..., dict]) -> Iterator[tuple[str, dict]]:
        from distributed import as_completed

        futures = {}
        for tid, args in tasks.items():
            futures[self.client.submit(fn, *args, pure=False, key=f"nrp-batch-{tid}-{os.urandom(4).hex()}")] = tid
        try:
            for fut in as_completed(list(futures), loop=self.client.loop):
                tid = futures.pop(fut)
                try:
                    res = dict(fut.result())
                    res["attempts"] = 1
                except Exception as exc:  # KilledWorker, lost data, cancelled
                    name = type(exc).__name__
                    res = (
                        died_result(1, f"Dask: {name}: {exc}")
                        if name == "KilledWorker"
                        else {
                            "status": "error",
                            "attempts": 1,
                            "load_s": 0.0,
                            "match_s": 0.0,
                            "worker": "",
                            "message": f"the cluster could not run this job ({name}: {exc}). Fix: check the Dask workers' logs.",
                        }
                    )
                yield tid, res
                fut.release()
        finally:
            for fut in futures:
                fut.cancel()

    def close(self) -> None:
        self.client.close()

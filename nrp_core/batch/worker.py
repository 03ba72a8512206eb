"""The task each worker runs: load both meshes, match them, hand the :class:`Map` back
(or, when the target is a trained model file, predict the scan's map onto its reference).

:func:`run_job` is a plain top-level function of picklable arguments, so the same code runs
in a local worker process and on a Dask worker. It calls exactly what ``nrp match`` calls
(:func:`nrp_core.mesh.load_shape` on both paths, then
:func:`nrp_core.match.match_shapes` with the job's mode and options), so a batch result
equals the single-pair result. It never raises for a bad job: every failure comes back as
``{"status": "error", "message": ...}``. The worker writes nothing; the coordinator writes
each map file atomically, so the output folder need not be visible to remote workers
(the input meshes must be).
"""

from __future__ import annotations

import os
import time
import warnings
from typing import Any

from nrp_core.errors import MeshRepairWarning


def run_job(job: dict[str, Any], cache_dir: str | None = None) -> dict[str, Any]:
    """Match one job (a :meth:`Job.to_dict`); returns a result dict.

    Keys: ``status`` (``"ok"``/``"error"``), ``message`` (str, the problem and the fix on
    error), ``map`` (:class:`nrp_core.maps.Map` when ok), ``load_s``, ``match_s`` (float
    seconds), ``worker`` (host:pid). ``cache_dir`` points the per-shape disk cache
    (eigenbases) at a folder shared by all workers; ``None`` keeps the worker's default
    (``$NRP_CACHE_DIR`` or the per-user cache); it is passed to the matcher as its ``cache``
    argument, no environment variable is set. A job whose meshes were repaired on loading
    (:class:`~nrp_core.errors.MeshRepairWarning`) is ok with ``message`` ``"repaired: ..."``.
    """
    import socket

    out: dict[str, Any] = {
        "status": "error",
        "message": "",
        "load_s": 0.0,
        "match_s": 0.0,
        "worker": f"{socket.gethostname()}:{os.getpid()}",
    }
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:  # mesh repairs: kept in the row's message
        warnings.simplefilter("always", MeshRepairWarning)
        _run_job(job, out, t0, str(cache_dir) if cache_dir else None)
    repairs = list(dict.fromkeys(str(w.message) for w in caught if issubclass(w.category, MeshRepairWarning)))
    if out["status"] == "ok" and repairs:
        out["message"] = "repaired: " + "; ".join(repairs)
    if out["status"] == "error" and not out["load_s"]:
        out["load_s"] = time.perf_counter() - t0
    return out


def _run_job(job: dict, out: dict[str, Any], t0: float, cache_dir: str | None) -> None:
    """Load and match (or predict) one job, filling ``out`` (status, message, timings, map);
    ``cache_dir``: the disk cache folder (None: the default)."""
    from nrp_core.errors import NRPInputError

    try:
        from nrp_core.batch.manifest import MODEL_SUFFIX
        from nrp_core.mesh import load_shape

        mode = job.get("mode", "auto")
        learned = mode == "learned" or (mode == "auto" and str(job["target"]).lower().endswith(MODEL_SUFFIX))
        source = load_shape(job["source"])
        if learned:  # exactly what 'nrp predict MODEL SCAN' runs
            from nrp_core.learn.model import LearnedModel
            from nrp_core.learn.predict import predict_map

            model = LearnedModel.load(job["target"])
            t1 = time.perf_counter()
            out["load_s"] = t1 - t0
            result = predict_map(
                model, source, source_name=str(job["source"]), cache=cache_dir, **dict(job.get("options") or {})
            )
        else:
            from nrp_core.match import match_shapes

            target = load_shape(job["target"])
            t1 = time.perf_counter()
            out["load_s"] = t1 - t0
            result = match_shapes(source, target, mode, dict(job.get("options") or {}), cache=cache_dir)
        out["match_s"] = time.perf_counter() - t1
        out.update(status="ok", map=result)
    except NRPInputError as exc:
        out["message"] = str(exc)
    except MemoryError:
        out["message"] = (
            "out of memory while matching this pair. Fix: run fewer workers (--workers) or decimate the meshes."
        )
    except TypeError as exc:  # most often an unknown option name passed through to the solver
        out["message"] = f"invalid options {job.get('options')}: {exc}. Fix: use the option names 'nrp match' accepts."
    except Exception as exc:  # any other failure stays one error row; the batch goes on
        out["message"] = (
            f"internal failure: {type(exc).__name__}: {exc}. Fix: run 'nrp --debug match' on this pair "
            "and report the traceback."
        )


def _exit_with_parent(parent_pid: int, every_s: float = 1.0) -> None:
    """Daemon thread body: end this worker when the batch that started it is gone (killed
    with SIGKILL, say), instead of idling forever as an orphan."""
    import threading

    def watch() -> None:
        while True:
            time.sleep(every_s)
            if os.getppid() != parent_pid:
                os._exit(0)

    threading.Thread(target=watch, name="nrp-batch-parent-watch", daemon=True).start()


def set_worker_threads(threads: int | None, parent_pid: int | None = None) -> None:
    """Local worker initialiser: cap BLAS/OpenMP threads (so N workers do not oversubscribe the
    cores), exit when ``parent_pid`` is gone, and exit
    quietly on Ctrl-C (the parent reports the interruption; an idle worker would otherwise
    print a KeyboardInterrupt traceback from its queue read)."""
    import signal

    signal.signal(signal.SIGINT, lambda signum, frame: os._exit(130))
    if parent_pid:
        _exit_with_parent(parent_pid)
    if threads:
        # NUMBA_NUM_THREADS: the SHOT kernel's threads (numba reads it when first imported, below)
        for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
            os.environ[var] = str(int(threads))  # effective when BLAS is not loaded yet
        try:
            import numpy  # noqa: F401  (load BLAS, then cap what is loaded)
            import scipy.linalg  # noqa: F401
            from threadpoolctl import threadpool_limits

            # kept alive for the life of this worker process
            set_worker_threads._limit = threadpool_limits(limits=int(threads))  # type: ignore[attr-defined]
        except ImportError:
            pass

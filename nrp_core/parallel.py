"""Independent work items of one match on the machine's cores, in threads.

The full matcher scores a dozen or more candidate maps and refines several finalists, each
independently of the others. Their work is numpy (nearest neighbours by BLAS products,
``argmin``, element-wise passes) and scipy sparse products, which release the GIL; but only
the BLAS products use more than one core on their own, so a whole match gains little from
multi-threaded BLAS. :func:`parallel_map`
therefore runs the items on as many threads as BLAS would use, with BLAS held to one thread
per item meanwhile, and returns the results in input order: each item computes exactly what
it computes alone.

The worker count follows the BLAS thread setting in effect (``OMP_NUM_THREADS`` or
``threadpoolctl``), so a job told to use one thread (a shared machine, a Dask worker) stays
on one core. Work items must not call into Blender; their progress ticks
(:mod:`nrp_core.progress`) call the caller's progress callback from the worker threads, so
that callback must be thread-safe (the add-on's job only records the numbers).
"""

from __future__ import annotations

import contextvars
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Iterable, TypeVar

from nrp_core.process_setting import ProcessSetting
from nrp_core.progress import tick

T = TypeVar("T")
R = TypeVar("R")


def _limit_blas_to_one():
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


#: BLAS at one thread while any parallel_map runs (the limit is process-wide; the last one out restores it)
_ONE_BLAS_THREAD = ProcessSetting(_limit_blas_to_one, lambda limiter: limiter.restore_original_limits())


def blas_threads() -> int:
    """The largest thread count of the BLAS libraries loaded in this process.

    1 without threadpoolctl: the Blender extension does not bundle it, so there the items run
    one after the other (``tests/test_addon_extension.py`` runs the add-on's code paths with
    only the bundled packages)."""
    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        return 1
    counts = [int(lib.get("num_threads") or 1) for lib in threadpool_info() if lib.get("user_api") == "blas"]
    return max(counts, default=1)


def parallel_map(func: Callable[[T], R], items: Iterable[T], *, workers: int | None = None) -> list[R]:
    """``[func(x) for x in items]``, on up to ``workers`` threads (default :func:`blas_threads`).

    With more than one worker, BLAS runs single-threaded until every item is done (then the
    previous limits are restored, once no other parallel_map of the process still runs). An
    exception in an item is raised here once the items already running have ended; items
    not yet started are dropped. The items run in copies of the caller's context, so their
    :func:`nrp_core.progress.tick` calls reach the caller's progress reporter.
    """
    items = list(items)
    n = min(len(items), blas_threads() if workers is None else int(workers))
    if n <= 1:
        out = []
        for i, x in enumerate(items):
            out.append(func(x))
            tick(done=None, detail=f"{i + 1} of {len(items)}")
        return out
    with _ONE_BLAS_THREAD.held():
        pool = ThreadPoolExecutor(max_workers=n)
        # each item in a copy of this context: its progress ticks reach the caller's reporter
        futures = [pool.submit(contextvars.copy_context().run, func, x) for x in items]
        try:
            return [f.result() for f in futures]
        except BaseException:
            for f in futures:  # items not started yet never start (a cancel takes effect at once)
                f.cancel()
            raise
        finally:
            pool.shutdown(wait=True)

"""Independent work items of one match on the machine's cores, in threads.

The full matcher scores a dozen or more candidate maps and refines several finalists, each
independently of the others. Their work is numpy (nearest neighbours by BLAS products,
``argmin``, element-wise passes) and scipy sparse products, which release the GIL; but only
the BLAS products use more than one core on their own, and on the 2-core machine a whole
FAUST_r match ran 4.9 s with one BLAS thread against 4.6 s with two. :func:`parallel_map`
therefore runs the items on as many threads as BLAS would use, with BLAS held to one thread
per item meanwhile, and returns the results in input order: each item computes exactly what
it computes alone.

The worker count follows the BLAS thread setting in effect (``OMP_NUM_THREADS`` or
``threadpoolctl``), so a job told to use one thread (a shared machine, a Dask worker) stays
on one core. Work items must not call back into Blender (progress reports stay on the
calling thread).
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Iterable, TypeVar

from nrp_core.process_setting import ProcessSetting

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
    exception in an item is raised here, after the others finished.
    """
    items = list(items)
    n = min(len(items), blas_threads() if workers is None else int(workers))
    if n <= 1:
        return [func(x) for x in items]
    with _ONE_BLAS_THREAD.held(), ThreadPoolExecutor(max_workers=n) as pool:
        futures = [pool.submit(func, x) for x in items]
        return [f.result() for f in futures]

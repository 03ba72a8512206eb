"""parallel_map: the results of the plain loop, in order, with BLAS limits restored."""

import threading

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from nrp_core.parallel import blas_threads, parallel_map


def _work(seed):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(300, 40))
    b = rng.normal(size=(500, 40))
    d = (a @ b.T) - 0.5 * (b * b).sum(1)
    return seed, int(np.argmax(d.sum(0))), threading.get_ident()


def test_results_equal_the_loop_in_input_order():
    items = list(range(9))
    with threadpool_limits(limits=2, user_api="blas"):
        par = parallel_map(_work, items, workers=2)
    seq = [_work(i) for i in items]
    assert [r[:2] for r in par] == [r[:2] for r in seq]


def test_blas_limits_are_restored_and_nested_calls_run_inline():
    with threadpool_limits(limits=2, user_api="blas"):
        before = blas_threads()
        inner = parallel_map(
            lambda _: (blas_threads(), parallel_map(lambda x: threading.get_ident(), range(3))), range(2), workers=2
        )
        assert blas_threads() == before
    for n_blas, idents in inner:
        assert n_blas == 1  # BLAS single-threaded inside the workers ...
        assert len(set(idents)) == 1  # ... so a nested call stays on its worker's thread


def test_one_worker_runs_on_the_calling_thread():
    here = threading.get_ident()
    assert {r[2] for r in parallel_map(_work, range(3), workers=1)} == {here}
    with threadpool_limits(limits=1, user_api="blas"):
        assert {r[2] for r in parallel_map(_work, range(3))} == {here}  # default follows BLAS


def test_an_item_error_is_raised():
    def bad(x):
        if x == 2:
            raise ValueError("item 2")
        return x

    with pytest.raises(ValueError, match="item 2"):
        parallel_map(bad, range(4), workers=2)

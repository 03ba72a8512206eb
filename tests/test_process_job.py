"""Jobs in a child process (nrp_core.process_job): result, progress, errors, cancel, a dead child."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

from nrp_core.errors import NRPCancelled, NRPInputError
from nrp_core.process_job import ProcessJob


def _wait(job, timeout=120):
    assert job.wait(timeout), "the job did not finish"
    return job


@pytest.mark.slow
def test_a_match_in_a_child_equals_the_same_match_here(tmp_path):
    import trimesh

    from nrp_core.cache import cache_settings
    from nrp_core.scene_calls import match_onto

    t = trimesh.creation.icosphere(3)
    V, F = np.asarray(t.vertices), np.asarray(t.faces)
    kwargs = {"reference": ("ref", V, F), "sources": [("src", V * [1.25, 1.0, 0.85], F)], "mode": "full"}
    seen = []
    job = ProcessJob(match_onto, kwargs, cache=(str(tmp_path / "cache"), 2**30)).start()
    while not job.done:
        seen.append(job.status)
        time.sleep(0.05)
    assert job.error is None, job.error
    with cache_settings(str(tmp_path / "cache2")):
        here = match_onto(**kwargs, progress=lambda f, m: None)
    assert np.array_equal(job.result["maps"]["src"].target, here["maps"]["src"].target)
    assert any("ZoomOut" in m for _, m in seen)  # progress came across from the child
    assert any(p.suffix == ".npz" for p in (tmp_path / "cache").rglob("*"))  # the child used the given cache


def _fails(progress):
    progress(0.5, "half")
    raise NRPInputError("broken input. Fix: none")


def _sleeps(progress, seconds=60.0):
    t = time.perf_counter()
    while time.perf_counter() - t < seconds:
        progress((time.perf_counter() - t) / seconds, "sleeping")
        time.sleep(0.01)
    return "woke"


def _dies(progress):
    progress(0.1, "about to die")
    os._exit(7)


@pytest.mark.slow
def test_errors_come_back_with_their_type_and_text():
    job = _wait(ProcessJob(_fails, {}).start())
    assert isinstance(job.error, NRPInputError) and "broken input" in str(job.error)
    assert job.result is None


@pytest.mark.slow
def test_cancel_ends_the_child_at_once():
    job = ProcessJob(_sleeps, {}).start()
    while job.status[1] != "sleeping":
        time.sleep(0.02)
    t = time.perf_counter()
    job.cancel()
    _wait(job, 10)
    assert time.perf_counter() - t < 1.0
    assert isinstance(job.error, NRPCancelled) and job.result is None and job.cancelled
    assert job._process.returncode is not None  # the process is gone, not left running


def test_a_child_that_dies_is_reported_not_waited_for():
    job = _wait(ProcessJob(_dies, {}).start(), 60)
    assert isinstance(job.error, RuntimeError) and "exit code 7" in str(job.error)

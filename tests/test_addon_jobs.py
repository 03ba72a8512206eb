"""The add-on's bpy-free parts: the worker-thread job (progress, cancel, errors) and colours."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from nrp_addon import colors
from nrp_addon.jobs import Job
from nrp_core.errors import NRPCancelled, NRPInputError


def _slow(progress, steps=200, gate=None):
    for i in range(steps):
        if gate is not None:
            gate.wait()
        progress(i / steps, f"step {i}")
    return "finished"


def test_job_returns_result_and_reports_progress():
    seen = []
    job = Job(lambda p: _slow(lambda f, m: (seen.append(f), p(f, m))[1], steps=50)).start()
    assert job.wait(10)
    assert job.result == "finished" and job.error is None
    assert seen == sorted(seen) and seen[-1] == pytest.approx(49 / 50)


def test_cancel_stops_at_the_next_progress_call():
    gate = threading.Event()
    job = Job(lambda p: _slow(p, steps=10_000, gate=gate)).start()
    job.cancel()
    gate.set()
    assert job.wait(10)
    assert isinstance(job.error, NRPCancelled) and job.result is None
    frac, _ = job.status
    assert frac < 0.01  # it stopped at once, not after the loop


def test_errors_are_handed_to_the_main_thread():
    def bad(progress):
        progress(0.5, "half")
        raise NRPInputError("broken input. Fix: none")

    job = Job(bad).start()
    assert job.wait(10)
    assert isinstance(job.error, NRPInputError) and "broken" in str(job.error)
    assert job.status == (0.5, "half")


def test_matched_vertices_share_colours_and_unmatched_are_grey():
    rng = np.random.default_rng(0)
    V = rng.normal(size=(300, 3))
    ref = colors.coordinate_colors(V)
    assert ref.dtype == np.float32 and ref.shape == (300, 4)
    assert np.all(ref[:, :3] > 0) and np.all(ref[:, :3] < 1) and np.all(ref[:, 3] == 1)
    match = rng.integers(-1, 300, size=120)
    pulled = colors.pull_colors(ref, match)
    ok = match >= 0
    assert np.array_equal(pulled[ok], ref[match[ok]])
    assert np.all(pulled[~ok] == colors.UNMATCHED)


def test_coordinate_colours_are_smooth_and_distinguish_far_points():
    t = np.linspace(0, 1, 101)
    V = np.stack([t, t**2, 1 - t], axis=1)
    c = colors.coordinate_colors(V)[:, :3].astype(np.float64)
    steps = np.linalg.norm(np.diff(c, axis=0), axis=1)
    assert steps.max() < 0.05  # neighbours get close colours
    assert np.linalg.norm(c[0] - c[-1]) > 0.5  # opposite ends clearly differ


def test_label_colours_one_per_label():
    labels = np.array([-1, 0, 1, 2, 3, 0, 1])
    c = colors.label_colors(labels)
    assert np.all(c[0] == colors.UNMATCHED)
    assert np.array_equal(c[1], c[5]) and np.array_equal(c[2], c[6])
    distinct = {tuple(np.round(x, 4)) for x in c[1:5]}
    assert len(distinct) == 4

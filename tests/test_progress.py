"""Progress ticks from deep inside a computation: stages, throttling, threads, cancellation."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from nrp_core.errors import NRPCancelled
from nrp_core.parallel import parallel_map
from nrp_core.progress import Reporter, reporting, reports_progress, stage, tick


def test_ticks_stay_inside_their_stage_and_never_go_back():
    seen = []
    rep = Reporter(lambda f, m: seen.append((f, m)), interval=0.0)
    rep.stage(0.2, 0.5, "first")
    for _ in range(200):
        rep.tick(detail="x")
    rep.tick(done=0.1)  # a known fraction below the creep: the bar does not move back
    rep.stage(0.5, 0.9, "second")
    rep.tick(done=0.5)
    fr = [f for f, _ in seen]
    assert fr == sorted(fr)
    first = [f for f, m in seen if m.startswith("first")]
    assert min(first) == 0.2 and max(first) < 0.5  # creeping fills at most 90% of the stage
    assert max(first) > 0.2 + 0.8 * 0.3  # ... and does fill it
    assert seen[-1] == (pytest.approx(0.7), "second")
    assert "first (x)" in {m for _, m in seen}


def test_ticks_are_throttled():
    calls = []
    rep = Reporter(lambda f, m: calls.append(f), interval=10.0)
    rep.stage(0.0, 1.0, "s")
    for _ in range(1000):
        rep.tick()
    assert len(calls) == 1  # only the stage start: every tick fell inside the interval


def test_tick_reaches_the_reporter_of_the_enclosing_block_only():
    seen = []
    tick()  # outside any block: nothing, no error
    with reporting(lambda f, m: seen.append(m), interval=0.0) as rep:
        rep.stage(0.0, 1.0, "outer")
        tick(detail="a")
        with reporting(None):  # a caller without a callback: ticks still reach the outer one
            tick(detail="b")
    tick(detail="c")
    assert seen == ["outer", "outer (a)", "outer (b)"]


def test_parallel_items_tick_the_callers_reporter():
    threads = set()
    lock = threading.Lock()

    def record(f, m):
        with lock:
            threads.add(threading.current_thread().name)

    def item(x):
        for _ in range(3):
            time.sleep(0.01)
            tick()
        return x * x

    with reporting(record, interval=0.0) as rep:
        rep.stage(0.0, 1.0, "items")
        out = parallel_map(item, range(6), workers=2)
    assert out == [x * x for x in range(6)]
    assert len(threads - {threading.current_thread().name}) >= 1  # worker threads reported


def test_a_cancel_inside_parallel_items_stops_at_once_and_drops_the_rest():
    started = []
    cancel = threading.Event()

    def progress(f, m):
        if cancel.is_set():
            raise NRPCancelled("cancelled by the user")

    def item(x):
        started.append(x)
        if x == 1:
            cancel.set()
        for _ in range(100):
            time.sleep(0.01)
            tick()
        return x

    t = time.perf_counter()
    with reporting(progress, interval=0.0) as rep, pytest.raises(NRPCancelled):
        rep.stage(0.0, 1.0, "items")
        parallel_map(item, range(40), workers=2)
    assert time.perf_counter() - t < 0.5  # not 40 items x 1 s / 2 threads
    assert len(started) <= 4


@reports_progress
def _staged(n, *, progress=None):
    stage(progress, 0.0, 0.5, "one")
    for _ in range(n):
        tick()
    stage(progress, 0.5, 1.0, "two")
    return n


def test_decorated_functions_take_a_plain_callback_or_none():
    seen = []
    assert _staged(3, progress=lambda f, m: seen.append((f, m))) == 3
    assert seen[0] == (0.0, "one") and seen[-1] == (0.5, "two")
    assert _staged(2) == 2  # no callback: runs as before


@pytest.mark.slow
def test_a_real_match_reports_often_and_can_be_cancelled_inside_a_stage(torus_pair, monkeypatch):
    """A match on two small meshes: every stage is announced, ticks arrive between them, and
    a cancel raised from inside a stage (not between stages) stops it."""
    from nrp_core import progress
    from nrp_core.match import match_shapes

    monkeypatch.setattr(progress, "DEFAULT_INTERVAL", 0.0)  # every tick forwarded
    a, b = torus_pair
    calls = []
    match_shapes(a, b, mode="full", progress=lambda f, m: calls.append((time.perf_counter(), f, m)))
    fr = [f for _, f, _ in calls]
    assert fr == sorted(fr) and fr[-1] == 1.0
    messages = {m.split(" (")[0] for _, _, m in calls}
    assert {"eigenbases", "descriptors", "ZoomOut: scoring candidates", "ZoomOut refinement"} <= messages
    assert any("(" in m for _, _, m in calls)  # ticks with details, from inside the stages

    def cancel_in_refinement(f, m):
        if m.startswith("ZoomOut refinement (two-way ZoomOut"):
            raise NRPCancelled("cancelled by the user")

    with pytest.raises(NRPCancelled):
        match_shapes(a, b, mode="full", progress=cancel_in_refinement)


@pytest.fixture(scope="module")
def torus_pair():
    import trimesh

    from nrp_core.mesh import make_shape

    t = trimesh.creation.torus(major_radius=1.0, minor_radius=0.35, major_sections=48, minor_sections=24)
    V, F = np.asarray(t.vertices), np.asarray(t.faces)
    bent = V.copy()
    bent[:, 2] += 0.15 * np.sin(2 * V[:, 0])
    return make_shape(bent, F, name="bent"), make_shape(V, F, name="torus")


def test_a_stage_that_starts_behind_the_bar_still_moves_it():
    seen = []
    rep = Reporter(lambda f, m: seen.append(f), interval=0.0)
    rep.stage(0.0, 0.5, "first")
    for _ in range(100):
        rep.tick()
    at = seen[-1]
    rep.stage(0.1, 0.2, "second")  # starts below where the bar is
    rep.tick()
    rep.tick()
    assert seen[-3] == at and seen[-1] > seen[-2] > at  # no jump back, and the ticks move it

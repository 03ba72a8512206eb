"""Progress reports and cancellation from deep inside a long computation.

A public entry point that takes a ``progress(fraction, message)`` callback (``match_shapes``,
``find_parts``, ``solve_puzzle``) runs under :func:`reporting` and announces its stages with
:meth:`Reporter.stage`. Code far below it (solver iterations, block loops, the items of
:func:`nrp_core.parallel.parallel_map`) calls :func:`tick`, without a callback argument of its
own: ``tick`` forwards, at most every ``interval`` seconds, a fraction inside the current
stage to the callback. The callback may raise (``NRPCancelled`` from the Blender add-on's
job when the user presses Esc): the exception leaves ``tick`` and unwinds the computation.

The active reporter is held in a :class:`contextvars.ContextVar`, so it belongs to one call
in one thread; ``parallel_map`` runs each item in a copy of the caller's context, so its
worker threads report to the same reporter. Outside any :func:`reporting` block ``tick`` does
nothing and costs one context-variable lookup.
"""

from __future__ import annotations

import functools
import threading
import time
from contextlib import contextmanager
from contextvars import ContextVar
from typing import Callable, Iterator

ProgressFn = Callable[[float, str], None]

#: the reporter of the innermost :func:`reporting` block of this context, or None
_CURRENT: ContextVar["Reporter | None"] = ContextVar("nrp_progress_reporter", default=None)

#: shortest time between two forwarded ticks, s (a cancel takes effect within about this)
DEFAULT_INTERVAL = 0.2
#: how far ticks may creep after a plain report whose stage end is unknown (share of the whole)
OPEN_STAGE_SPAN = 0.05
#: least room a stage gets above the bar's position when it starts (share of the whole)
_MIN_ROOM = 0.01
#: share of a stage that creeping ticks (those without a known fraction) may fill
_CREEP_LIMIT = 0.9
#: each creeping tick moves this share of the distance still left to the creep limit
_CREEP_RATE = 0.04


class Reporter:
    """Forwards stage starts and throttled ticks to ``fn(fraction, message)``.

    ``fraction`` is in [0, 1] and never decreases; ``interval`` (seconds, default
    :data:`DEFAULT_INTERVAL`) is the shortest time between two forwarded ticks (a stage start
    is always forwarded). Thread-safe: items of a parallel map tick the same reporter from
    several threads.
    """

    def __init__(self, fn: ProgressFn, interval: float | None = None) -> None:
        self._fn = fn
        self._interval = DEFAULT_INTERVAL if interval is None else float(interval)
        self._lock = threading.Lock()
        self._lo, self._hi, self._message = 0.0, 1.0, ""
        self._creep = 0.0
        self._fraction = 0.0
        self._last = time.monotonic()

    def stage(self, lo: float, hi: float, message: str) -> None:
        """Start a stage that spans ``[lo, hi]`` of the whole; reports ``lo`` at once."""
        with self._lock:
            # a stage that starts below where the bar already is (ticks crept past its start)
            # starts from there, with at least a sliver of room, so its ticks still move the bar
            self._lo = max(float(lo), self._fraction)
            self._hi = min(1.0, max(float(hi), self._lo + _MIN_ROOM))
            self._message, self._creep = str(message), 0.0
            self._fraction = self._lo
            self._last = time.monotonic()
            fraction, text = self._fraction, self._message
        self._fn(fraction, text)

    def __call__(self, fraction: float, message: str) -> None:
        """A plain ``progress(fraction, message)`` report (from this computation's own code or a
        nested one's): a stage that starts at ``fraction`` and whose end is not known, so ticks
        after it creep at most :data:`OPEN_STAGE_SPAN` further."""
        fraction = min(max(float(fraction), 0.0), 1.0)
        self.stage(fraction, fraction + OPEN_STAGE_SPAN, message)

    def tick(self, done: float | None = None, detail: str = "") -> None:
        """Report progress inside the current stage, at most every ``interval`` seconds.

        ``done``: the share of the stage done, when the caller knows it (0-1); without it the
        bar creeps towards 90% of the stage. ``detail`` is appended to the stage's message.
        Raises whatever the callback raises.
        """
        now = time.monotonic()
        with self._lock:
            if now - self._last < self._interval:
                return
            self._last = now
            if done is None:
                self._creep += (1.0 - self._creep) * _CREEP_RATE
                share = _CREEP_LIMIT * self._creep
            else:
                share = min(max(float(done), 0.0), 1.0)
            self._fraction = max(self._fraction, self._lo + (self._hi - self._lo) * share)
            fraction = self._fraction
            text = f"{self._message} ({detail})" if detail else self._message
        self._fn(fraction, text)


@contextmanager
def reporting(fn: ProgressFn | None, interval: float | None = None) -> Iterator[Reporter | None]:
    """Make a :class:`Reporter` over ``fn`` the target of :func:`tick` for this block.

    Yields the reporter, or ``None`` when ``fn`` is None: ticks inside then still reach an
    enclosing block's reporter (a caller that passes no callback of its own, inside a job
    that reports, stays cancellable).
    """
    if fn is None:
        yield None
        return
    reporter = Reporter(fn, interval)
    token = _CURRENT.set(reporter)
    try:
        yield reporter
    finally:
        _CURRENT.reset(token)


def reports_progress(fn: Callable) -> Callable:
    """Decorator: run ``fn(..., progress=callback)`` inside :func:`reporting` over that callback.

    ``fn`` receives the :class:`Reporter` (or None) as its ``progress`` argument and announces
    its stages with :func:`stage`; callers keep passing a plain ``progress(fraction, message)``.
    """

    @functools.wraps(fn)
    def wrapper(*args, progress: ProgressFn | None = None, **kwargs):
        with reporting(progress) as reporter:
            return fn(*args, progress=reporter, **kwargs)

    return wrapper


def stage(reporter: Reporter | None, lo: float, hi: float, message: str) -> None:
    """``reporter.stage(lo, hi, message)`` when there is a reporter."""
    if reporter is not None:
        reporter.stage(lo, hi, message)


def tick(done: float | None = None, detail: str = "") -> None:
    """Tick the reporter of the enclosing :func:`reporting` block, if any (see :meth:`Reporter.tick`)."""
    reporter = _CURRENT.get()
    if reporter is not None:
        reporter.tick(done, detail)

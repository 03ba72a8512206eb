"""Run one nrp_core computation in a worker thread, with progress and cancel (no bpy).

The Blender UI polls a :class:`Job` from a modal timer: it reads ``fraction`` and
``message`` for the progress bar and calls :meth:`Job.cancel` on Esc. The worker
only computes numpy arrays; it never touches bpy (only the main thread may).
Cancelling works through the core's progress API: the next ``progress(fraction,
message)`` call raises :class:`nrp_core.errors.NRPCancelled`.
"""

from __future__ import annotations

import threading
import time
from typing import Any, Callable

from nrp_core.errors import NRPCancelled
from nrp_core.job_state import JobState

ProgressFn = Callable[[float, str], None]


class Job(JobState):
    """``fn(progress) -> result`` run in a daemon thread.

    After :attr:`done` exactly one of ``result`` / ``error`` is meaningful:
    ``error`` is the exception the function raised (``NRPCancelled`` after a cancel).
    """

    def __init__(self, fn: Callable[[ProgressFn], Any]) -> None:
        super().__init__("starting")
        self._fn = fn
        self._thread = threading.Thread(target=self._run, name="nrp-job", daemon=True)

    # -- worker side
    def progress(self, fraction: float, message: str) -> None:
        """The core's progress callback: records progress, raises when cancelled."""
        self._set_status(fraction, message)
        if self._cancel.is_set():
            raise NRPCancelled("cancelled by the user")

    def _run(self) -> None:
        try:
            self.progress(0.0, "starting")
            self.result = self._fn(self.progress)
        except BaseException as exc:  # handed to the main thread, never lost
            self.error = exc
        finally:
            self.elapsed = time.perf_counter() - self.started
            self._done.set()

    # -- main-thread side
    def start(self) -> "Job":
        self.started = time.perf_counter()
        self._thread.start()
        return self

"""What a background job shares with the thread that polls it: progress, cancel, outcome (no bpy).

:class:`JobState` is the polling side of a job that runs elsewhere (a worker thread,
``nrp_addon.jobs.Job``; a child process, :class:`nrp_core.process_job.ProcessJob`): the
latest ``(fraction, message)``, a cancel flag, and, once :attr:`done`, exactly one
meaningful of ``result`` / ``error``.
"""

from __future__ import annotations

import threading
from typing import Any


class JobState:
    """Progress, cancel flag and outcome of one job; thread-safe."""

    def __init__(self, message: str = "starting") -> None:
        self._cancel = threading.Event()
        self._done = threading.Event()
        self._lock = threading.Lock()
        self._fraction = 0.0
        self._message = message
        self.result: Any = None
        self.error: BaseException | None = None
        self.started = 0.0
        self.elapsed = 0.0

    def _set_status(self, fraction: float, message: str) -> None:
        with self._lock:
            self._fraction = min(max(float(fraction), 0.0), 1.0)
            self._message = str(message)

    def cancel(self) -> None:
        """Ask the job to stop (how fast it does depends on where it runs)."""
        self._cancel.set()

    @property
    def cancelled(self) -> bool:
        return self._cancel.is_set()

    @property
    def done(self) -> bool:
        return self._done.is_set()

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the job is done or ``timeout`` seconds passed; True when done."""
        return self._done.wait(timeout)

    @property
    def status(self) -> tuple[float, str]:
        """The latest ``(fraction in [0, 1], message)``."""
        with self._lock:
            return self._fraction, self._message

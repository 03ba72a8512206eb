"""A text progress bar on stderr: jobs done, errors, rate (jobs / min) and time left."""

from __future__ import annotations

import sys
import time
from typing import TextIO


def _clock(seconds: float) -> str:
    s = int(round(max(seconds, 0.0)))
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:d}:{s:02d}"


class ProgressBar:
    """``total`` jobs of which ``skipped`` were already finished and ``invalid`` cannot run.

    On a terminal the bar redraws in place; otherwise (logs, pipes) it prints one line per
    finished job at most every ``interval`` seconds, plus the last one. The rate counts
    only jobs run in this session, so resumed runs do not overstate it.
    """

    def __init__(
        self,
        total: int,
        skipped: int = 0,
        invalid: int = 0,
        *,
        stream: TextIO | None = None,
        enabled: bool = True,
        interval: float = 2.0,
        width: int = 30,
    ):
        self.total, self.skipped, self.invalid = int(total), int(skipped), int(invalid)
        self.done = 0
        self.errors = int(invalid)
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.interval = interval
        self.width = width
        self.t0 = time.perf_counter()
        self._last = -1e9
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())

    @property
    def rate_per_min(self) -> float:
        el = time.perf_counter() - self.t0
        return 60.0 * self.done / el if el > 0 and self.done else 0.0

    def line(self) -> str:
        finished = self.skipped + self.invalid + self.done
        frac = finished / self.total if self.total else 1.0
        fill = int(round(self.width * frac))
        left = self.total - finished
        rate = self.rate_per_min
        eta = _clock(60.0 * left / rate) if rate > 0 else "?"
        return (
            f"[{'#' * fill}{'.' * (self.width - fill)}] {finished}/{self.total} jobs"
            f" ({self.errors} error(s){f', {self.skipped} reused' if self.skipped else ''})"
            f" {rate:.2f} jobs/min, elapsed {_clock(time.perf_counter() - self.t0)}, left {eta}"
        )

    def update(self, ok: bool) -> None:
        self.done += 1
        self.errors += 0 if ok else 1
        self.draw()

    def draw(self, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        last = self.skipped + self.invalid + self.done >= self.total
        if self._tty:
            self.stream.write("\r" + self.line() + ("\n" if last else ""))
        elif force or last or now - self._last >= self.interval:
            self.stream.write(self.line() + "\n")
        else:
            return
        self._last = now
        self.stream.flush()

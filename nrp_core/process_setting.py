"""A process-wide setting changed while any caller needs it, restored when the last one is done.

Two of nrp's speed settings belong to the whole process, not to one call: numpy's huge-page
advice (:mod:`nrp_core.memory`) and the BLAS thread count (:mod:`nrp_core.parallel`). When
two threads of a host (Blender's job thread and a script, two tasks of a Dask worker) match at
once, a plain save-change-restore per call can interleave so that the first to finish puts
back the original value while the other still runs, and the last to finish "restores" the
changed one for good. :class:`ProcessSetting` counts its users under a lock instead: the first
one in changes the setting, the last one out restores what was there before the first.
"""

from __future__ import annotations

import contextlib
import threading
from typing import Any, Callable, Iterator


class ProcessSetting:
    """``change() -> token`` applies the setting and returns what ``restore(token)`` needs to undo it."""

    def __init__(self, change: Callable[[], Any], restore: Callable[[Any], None]):
        self._change, self._restore = change, restore
        self._lock = threading.Lock()
        self._users = 0
        self._token: Any = None

    @contextlib.contextmanager
    def held(self) -> Iterator[None]:
        """The setting is in effect within the block (and for as long as any other holder's block runs)."""
        with self._lock:
            if self._users == 0:
                self._token = self._change()
            self._users += 1
        try:
            yield
        finally:
            with self._lock:
                self._users -= 1
                if self._users == 0:
                    token, self._token = self._token, None
                    self._restore(token)

"""How a task hands its work, and the add-on's cache, to nrp_core (no bpy).

:func:`core_call` is the one place where the cache chosen on the main thread (the
preferences, :func:`nrp_addon.prefs.cache_dir`) is given to nrp_core. It returns a
:class:`CoreCall`: an nrp_core function with its keyword arguments (plain data: arrays,
names, numbers), run in the calling (worker) thread by :meth:`CoreCall.run` or in a child
process by :meth:`CoreCall.start_process`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

from nrp_core.cache import DiskCache, cache_settings


@dataclass(frozen=True)
class CacheChoice:
    """The cache one run gives nrp_core: its folder (None: the core's default) and size limit in bytes
    (None: no limit). Read on the main thread, passed to the worker as plain data."""

    directory: str | None = None
    max_bytes: int | None = None


@dataclass(frozen=True)
class CoreCall:
    """``function(**kwargs, **more)``: a module-level nrp_core function and its plain-data arguments.

    ``settings``: ``(absolute folder or None, max_bytes or None)`` for
    :func:`nrp_core.cache.cache_settings` around the call, or None for the core's default cache.
    Made by :func:`core_call` only.
    """

    function: Callable[..., Any]
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    settings: tuple[str | None, int | None] | None = None

    def run(self, **more: Any) -> Any:
        """Call it in this thread (any thread; it touches no bpy). ``more``: e.g. ``progress=``."""
        if self.settings is None:
            return self.function(**self.kwargs, **more)
        with cache_settings(*self.settings):
            return self.function(**self.kwargs, **more)

    def start_process(self):
        """Start it in a child process (:class:`nrp_core.process_job.ProcessJob`, which adds
        ``progress=``); the function must be importable by name there. Raises ``OSError`` /
        ``RuntimeError`` / ``ValueError`` when no process can be started."""
        from nrp_core.process_job import ProcessJob

        return ProcessJob(self.function, dict(self.kwargs), cache=self.settings).start()


def core_call(
    function: Callable[..., Any],
    kwargs: Mapping[str, Any],
    cache: CacheChoice | str | os.PathLike | None,
    *,
    takes_cache: bool = True,
) -> CoreCall:
    """The call of ``function(**kwargs)`` with the add-on's cache ``cache``.

    ``cache``: a :class:`CacheChoice` (folder and size limit), a folder path, or None (the
    core's default: ``$NRP_CACHE_DIR`` or the per-user cache). A relative folder or ``~`` is
    made absolute here. ``takes_cache``: ``function`` has a ``cache=`` argument (the
    :mod:`nrp_core.scene_calls` entry points); the cache is then passed to it as a
    :class:`nrp_core.cache.DiskCache`. Otherwise (a task's own compute step that calls several
    core functions) it is set for the call's duration with :func:`nrp_core.cache.cache_settings`,
    a context variable of this thread and the threads the core starts; no environment variable
    is changed.
    """
    if cache is None:
        return CoreCall(function, dict(kwargs))
    if not isinstance(cache, CacheChoice):
        cache = CacheChoice(os.fspath(cache))
    directory = os.path.abspath(os.path.expanduser(cache.directory)) if cache.directory else None
    if takes_cache:
        store = DiskCache(Path(directory) if directory else None, max_bytes=cache.max_bytes)
        return CoreCall(function, {**kwargs, "cache": store})
    return CoreCall(function, dict(kwargs), (directory, cache.max_bytes))

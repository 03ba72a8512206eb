"""On-disk cache of per-shape results (eigenbases, descriptors), keyed by content.

Entries are ``.npz`` files named by a SHA-256 over the geometry bytes and the
parameters. Writes are atomic; reads use ``allow_pickle=False`` and any entry that
fails to load, misses a key or carries a different key hash is recomputed, never
trusted. No global state: a :class:`DiskCache` is a small value object, passed as the
``cache`` argument of the public calls (:func:`nrp_core.match.match_shapes`,
:func:`nrp_core.parts.find_parts`, :func:`nrp_core.puzzle.solve_puzzle`, the functions of
:mod:`nrp_core.scene_calls`) down to the readers (:func:`nrp_core.spectral.eigenbasis`).
Without one, the cache is that of the enclosing :func:`cache_settings` / :func:`using_cache`
block (a context variable: one call in one thread, carried into
:func:`nrp_core.parallel.parallel_map`'s threads), else ``$NRP_CACHE_DIR``, else the
per-user cache folder.

A cache may have a size limit (``max_bytes``): after each write the least recently used
entries (by modification time; a hit refreshes it) are removed until the entries fit.
Only files named like entries (``<kind>/<64 hex digits>.npz``) are ever counted or removed,
so pointing the cache at a folder that holds other files is harmless.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import sys
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator, Mapping

import numpy as np

from nrp_core.fileio import atomic_path

CACHE_FORMAT = 1

_ENTRY_NAME = re.compile(r"[0-9a-f]{64}\.npz")

#: the cache of the innermost :func:`cache_settings` / :func:`using_cache` block
_SETTINGS: ContextVar["DiskCache | None"] = ContextVar("nrp_cache_settings", default=None)


@contextmanager
def cache_settings(directory: str | os.PathLike | None = None, max_bytes: int | None = None) -> Iterator[None]:
    """Within this block, caches created without an explicit directory (``cache=None``) use
    ``directory`` (None: the usual default) and keep their entries under ``max_bytes`` bytes
    (None: no limit). Affects only this thread's call and the threads it starts through
    :func:`nrp_core.parallel.parallel_map`; no environment variable is changed."""
    if max_bytes is not None and int(max_bytes) <= 0:
        raise ValueError(f"max_bytes must be positive, got {max_bytes}")
    with using_cache(
        DiskCache(
            Path(directory).expanduser() if directory else None,
            max_bytes=int(max_bytes) if max_bytes is not None else None,
        )
    ):
        yield


@contextmanager
def using_cache(cache: "DiskCache | str | os.PathLike | bool | None") -> Iterator["DiskCache"]:
    """Within this block, ``cache=None`` means ``cache`` (normalised by :func:`as_disk_cache`,
    which is what the block yields). For code that takes no ``cache`` argument yet; like
    :func:`cache_settings` it affects only this call and the threads it starts through
    :func:`nrp_core.parallel.parallel_map`."""
    store = as_disk_cache(cache)
    token = _SETTINGS.set(store)
    try:
        yield store
    finally:
        _SETTINGS.reset(token)


def _entries(directory: Path) -> list[tuple[float, int, Path]]:
    """``(mtime, bytes, path)`` of every cache entry under ``directory`` (missing folder: none)."""
    out = []
    try:
        kinds = [d for d in directory.iterdir() if d.is_dir()]
    except OSError:
        return out
    for kind in kinds:
        try:
            files = list(kind.iterdir())
        except OSError:
            continue
        for f in files:
            if _ENTRY_NAME.fullmatch(f.name):
                try:
                    st = f.stat()
                except OSError:
                    continue
                out.append((st.st_mtime, st.st_size, f))
    return out


def cache_usage(directory: str | os.PathLike | None = None) -> tuple[int, int]:
    """``(bytes, entries)`` held by the cache in ``directory`` (default: :func:`default_cache_dir`)."""
    entries = _entries(Path(directory) if directory else default_cache_dir())
    return sum(e[1] for e in entries), len(entries)


def prune_cache(directory: str | os.PathLike, max_bytes: int) -> int:
    """Remove the least recently used entries until the rest fit in ``max_bytes``; returns bytes removed."""
    entries = sorted(_entries(Path(directory)), key=lambda e: e[0])
    total = sum(e[1] for e in entries)
    removed = 0
    for _, size, path in entries:
        if total <= max_bytes:
            break
        try:
            path.unlink()
        except OSError:
            continue
        total -= size
        removed += size
    return removed


def clear_cache(directory: str | os.PathLike | None = None) -> int:
    """Remove every entry of the cache in ``directory`` (default: :func:`default_cache_dir`);
    returns the bytes removed. Other files in the folder are left alone."""
    removed = 0
    for _, size, path in _entries(Path(directory) if directory else default_cache_dir()):
        try:
            path.unlink()
            removed += size
        except OSError:
            pass
    return removed


def default_cache_dir() -> Path:
    """The cache directory: that of the enclosing :func:`cache_settings` block, else
    ``$NRP_CACHE_DIR``, else the platform's per-user cache folder."""
    settings = _SETTINGS.get()
    if settings is not None and settings.directory is not None:
        return Path(settings.directory)
    env = os.environ.get("NRP_CACHE_DIR")
    if env:
        return Path(env).expanduser()
    if sys.platform == "win32":
        base = Path(os.environ.get("LOCALAPPDATA", Path.home() / "AppData" / "Local"))
    elif sys.platform == "darwin":
        base = Path.home() / "Library" / "Caches"
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
    return base / "nrp"


def content_key(kind: str, arrays: Mapping[str, np.ndarray], params: Mapping[str, object]) -> str:
    """SHA-256 hex digest of ``kind``, the arrays (dtype, shape, bytes) and JSON params."""
    h = hashlib.sha256()
    h.update(f"nrp-cache-v{CACHE_FORMAT}:{kind}".encode())
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"|{name}:{a.dtype.str}:{a.shape}|".encode())
        h.update(a.tobytes())
    h.update(json.dumps(params, sort_keys=True, default=str).encode())
    return h.hexdigest()


@dataclass(frozen=True)
class DiskCache:
    """A directory of content-keyed ``.npz`` entries.

    ``enabled=False`` turns every lookup into a plain computation (nothing is read or
    written), which is what tests of the uncached path and read-only installs use.
    """

    directory: Path | None = None
    enabled: bool = True
    max_bytes: int | None = None

    def path_for(self, kind: str, key: str) -> Path:
        base = Path(self.directory) if self.directory is not None else default_cache_dir()
        return base / kind / f"{key}.npz"

    def load(self, kind: str, key: str, required: tuple[str, ...]) -> dict[str, np.ndarray] | None:
        """Return the entry's arrays, or None when absent, corrupt or incomplete."""
        if not self.enabled:
            return None
        path = self.path_for(kind, key)
        if not path.is_file():
            return None
        try:
            with np.load(path, allow_pickle=False) as z:
                if "_key" not in z.files or str(z["_key"]) != key:
                    return None
                if any(r not in z.files for r in required):
                    return None
                out = {name: np.array(z[name]) for name in z.files if name != "_key"}
        except Exception:  # corrupt, truncated, wrong format: recompute
            return None
        for name in required:
            if out[name].dtype.kind in "fc" and not np.all(np.isfinite(out[name])):
                return None
        if self.max_bytes is not None:
            try:
                os.utime(path)  # a hit makes the entry the most recently used
            except OSError:
                pass
        return out

    def store(self, kind: str, key: str, arrays: Mapping[str, np.ndarray]) -> None:
        """Write an entry atomically; a failing write (read-only disk) is not an error."""
        if not self.enabled:
            return
        path = self.path_for(kind, key)
        try:
            with atomic_path(path) as tmp:
                np.savez(tmp, _key=np.array(key), **{k: np.asarray(v) for k, v in arrays.items()})
        except OSError:
            return
        if self.max_bytes is not None:
            prune_cache(path.parent.parent, self.max_bytes)

    def get_or_compute(
        self,
        kind: str,
        key: str,
        compute: Callable[[], Mapping[str, np.ndarray]],
        required: tuple[str, ...],
    ) -> tuple[dict[str, np.ndarray], bool]:
        """Return ``(arrays, hit)``: the cached entry, or ``compute()`` stored for next time."""
        found = self.load(kind, key, required)
        if found is not None:
            return found, True
        arrays = {k: np.asarray(v) for k, v in compute().items()}
        self.store(kind, key, arrays)
        return arrays, False


def as_disk_cache(cache: "DiskCache | str | os.PathLike | bool | None") -> DiskCache:
    """Normalise a ``cache`` argument: None/True = default directory, False = disabled,
    a :class:`DiskCache` as is, a path = that directory."""
    if cache is None or cache is True:
        return _SETTINGS.get() or DiskCache()
    if cache is False:
        return DiskCache(enabled=False)
    if isinstance(cache, DiskCache):
        return cache
    return DiskCache(Path(cache))

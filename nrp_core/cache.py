"""On-disk cache of per-shape results (eigenbases, descriptors), keyed by content.

Entries are ``.npz`` files named by a SHA-256 over the geometry bytes and the
parameters. Writes are atomic; reads use ``allow_pickle=False`` and any entry that
fails to load, misses a key or carries a different key hash is recomputed, never
trusted. No global state: a :class:`DiskCache` is a small value object, and the
directory comes from an argument, ``$NRP_CACHE_DIR``, or the per-user cache folder.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from nrp_core.fileio import atomic_path

CACHE_FORMAT = 1


def default_cache_dir() -> Path:
    """The per-user cache directory: ``$NRP_CACHE_DIR`` or the platform's cache folder."""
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
            pass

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
        return DiskCache()
    if cache is False:
        return DiskCache(enabled=False)
    if isinstance(cache, DiskCache):
        return cache
    return DiskCache(Path(cache))

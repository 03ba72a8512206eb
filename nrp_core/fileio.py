"""Atomic file writes: a killed run never leaves a half-written result."""

from __future__ import annotations

import contextlib
import io
import os
import tempfile
import zipfile
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from nrp_core.errors import NRPOutputError


def current_umask() -> int:
    """The process's file-creation mask, read without changing it where the OS allows.

    Linux: from ``/proc/self/status``; elsewhere the classic set-and-restore of
    :func:`os.umask` (which briefly changes process state).
    """
    with contextlib.suppress(OSError, ValueError):
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    The temporary file lives in the same directory (so the rename is atomic on POSIX
    and Windows) and keeps ``path``'s suffix unless ``suffix`` is given, since some
    writers (``np.savez``) append their own extension otherwise. On any exception the
    temporary file is removed and ``path`` is left untouched. The file gets the mode a
    plain ``open`` would give it (``0o666`` less the umask), not ``mkstemp``'s ``0o600``.
    """
    path = Path(path)
    suffix = path.suffix if suffix is None else suffix
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".tmp{suffix}", dir=path.parent)
    except OSError as exc:  # read-only folder, a file where a folder should be, /proc ...
        raise NRPOutputError(
            f"cannot write '{path}': {exc.strerror or exc}. Fix: choose an output path in a folder you can write to."
        ) from None
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        if tmp.exists():
            os.chmod(tmp, 0o666 & ~current_umask())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write UTF-8 ``text`` to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_save(path: str | os.PathLike, writer: Callable[[Path], None]) -> None:
    """Call ``writer(tmp_path)`` and move the result onto ``path`` atomically."""
    with atomic_path(path) as tmp:
        writer(tmp)


def save_npz_deterministic(path: str | os.PathLike, arrays: dict, compress: bool = True) -> None:
    """Write ``arrays`` as an ``.npz`` atomically, byte-identical for identical inputs.

    ``numpy.savez`` stamps each zip entry with the current time; here every entry gets a
    fixed timestamp and the keys are written in sorted order. ``np.load`` reads it as usual.
    """
    with atomic_path(path, suffix=".npz") as tmp:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED) as zf:
            for key in sorted(arrays):
                buf = io.BytesIO()
                np.lib.format.write_array(buf, np.asanyarray(arrays[key]), allow_pickle=False)
                info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zf.compression
                info.external_attr = 0o644 << 16
                zf.writestr(info, buf.getvalue())

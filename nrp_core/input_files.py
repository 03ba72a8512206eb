"""One checked way to open an input file: refuse what cannot be read *before* reading it.

Every reader of user files (meshes, map files, model files, fields, ground truths,
manifests) calls :func:`check_input_file` (or :func:`open_input` / :func:`read_input_bytes`)
first. Each problem is one :class:`~nrp_core.errors.NRPInputError` that names the file,
what is wrong and the fix:

- no such file (or a dangling symbolic link);
- a symbolic link loop;
- a folder;
- not a regular file (a FIFO, a character or block device such as ``/dev/zero``, a socket):
  reading one could block for ever or never end;
- permission denied (not "corrupt");
- larger than the limit of its kind (:data:`MAX_BYTES`), refused before any byte is read.

:func:`open_input` opens with ``O_NONBLOCK`` where the system has it and checks the opened
descriptor again, so a file swapped for a FIFO between the check and the open cannot hang
the reader either. Nothing here unpickles: readers keep ``np.load(..., allow_pickle=False)``.
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path
from typing import BinaryIO

from nrp_core.errors import NRPInputError

_GB = 1 << 30
_MB = 1 << 20

#: Largest file accepted per kind, in bytes. A mesh above 2 GB holds far more than the
#: matcher's face limit (:data:`nrp_core.mesh.validate.MAX_FACES`) in any format; map and
#: field files of the largest accepted mesh (2 million vertices, top-k 5 included) stay
#: well below 1 GB; a model file holds a few layers and one classifier over the reference
#: (tens of MB); a manifest is text with one line per job (64 MB is about a million jobs).
MAX_BYTES: dict[str, int] = {
    "mesh": 2 * _GB,
    "map": 1 * _GB,
    "ground truth": 1 * _GB,
    "field": 1 * _GB,
    "model": 1 * _GB,
    "manifest": 64 * _MB,
    "file": 2 * _GB,
}

_SPECIAL = (
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def _size(n: int) -> str:
    """``n`` bytes in words: ``'2.0 GB'``, ``'64.0 MB'``, ``'12 bytes'``."""
    if n >= _GB:
        return f"{n / _GB:.1f} GB"
    if n >= _MB:
        return f"{n / _MB:.1f} MB"
    return f"{n} bytes"


def _kind_of(mode: int) -> str | None:
    for test, words in _SPECIAL:
        if test(mode):
            return words
    return None


def _limit(kind: str, max_bytes: int | None) -> int:
    return int(max_bytes) if max_bytes is not None else MAX_BYTES.get(kind, MAX_BYTES["file"])


def _refuse(kind: str, p: Path, what: str, fix: str) -> NRPInputError:
    return NRPInputError(f"cannot read {kind} '{p}': {what}. Fix: {fix}")


def _check_stat(st: os.stat_result, p: Path, kind: str, max_bytes: int | None) -> None:
    if stat.S_ISDIR(st.st_mode):
        raise _refuse(kind, p, "it is a folder, not a file", f"pass the {kind} file itself (inside that folder).")
    if not stat.S_ISREG(st.st_mode):
        words = _kind_of(st.st_mode) or "a special file"
        raise _refuse(
            kind,
            p,
            f"it is not a regular file but {words}, which nrp does not read (it could block or never end)",
            f"save the {kind} to an ordinary file and pass that.",
        )
    limit = _limit(kind, max_bytes)
    if st.st_size > limit:
        raise _refuse(
            kind,
            p,
            f"the file is {_size(st.st_size)}, above the {_size(limit)} limit for a {kind} "
            f"(nrp_core.input_files.MAX_BYTES['{kind}'])",
            "decimate or split the data (a mesh: Blender's Decimate modifier), or check that this is the right file.",
        )


def check_input_file(path: str | os.PathLike, kind: str = "file", *, max_bytes: int | None = None) -> Path:
    """Check that ``path`` is a readable regular file within the size limit of ``kind``.

    ``kind`` is a word for messages and the key of :data:`MAX_BYTES` (``"mesh"``, ``"map"``,
    ``"ground truth"``, ``"field"``, ``"model"``, ``"manifest"``); ``max_bytes`` overrides the
    limit. Returns the path as a :class:`~pathlib.Path`; raises :class:`NRPInputError`
    (see the module docstring). Reads no byte of the file.
    """
    p = Path(path)
    if "\x00" in str(p):
        raise _refuse(kind, p, "the path holds a NUL byte", "pass a valid file name.")
    try:
        st = os.stat(p)
    except FileNotFoundError:
        if os.path.islink(p):
            raise _refuse(
                kind,
                p,
                "it is a symbolic link to a file that does not exist",
                "point the link at the file, or pass the file itself.",
            ) from None
        raise _refuse(kind, p, "no such file", "check the path (and the current folder).") from None
    except PermissionError:
        raise _refuse(
            kind,
            p,
            "permission denied (a folder on the path cannot be entered)",
            "give yourself access (chmod) or copy the file somewhere readable.",
        ) from None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise _refuse(
                kind,
                p,
                "it is a symbolic link loop (the links point at each other)",
                "replace the link with the file itself.",
            ) from None
        if exc.errno == errno.ENOTDIR:
            raise _refuse(
                kind, p, "no such file (a part of the path is a file, not a folder)", "check the path."
            ) from None
        if exc.errno == errno.ENAMETOOLONG:
            raise _refuse(kind, p, "the path is too long", "pass a shorter path.") from None
        raise _refuse(kind, p, f"the system refused to look at it ({exc.strerror or exc})", "check the path.") from None
    _check_stat(st, p, kind, max_bytes)
    if not os.access(p, os.R_OK):
        raise _permission(kind, p)
    return p


def _permission(kind: str, p: Path) -> NRPInputError:
    return _refuse(
        kind,
        p,
        "permission denied (the file exists but this user may not read it)",
        f"make it readable (chmod u+r '{p}') or run nrp as a user who may read it.",
    )


def open_input(path: str | os.PathLike, kind: str = "file", *, max_bytes: int | None = None) -> BinaryIO:
    """:func:`check_input_file`, then open for binary reading; the caller closes the file.

    The descriptor is opened non-blocking and checked again (regular file, size), so a
    path that changed into a FIFO or device after the check is refused, not read.
    """
    p = check_input_file(path, kind, max_bytes=max_bytes)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(p, flags)
    except PermissionError:
        raise _permission(kind, p) from None
    except OSError as exc:
        raise _refuse(
            kind, p, f"it cannot be opened ({exc.strerror or exc})", "check the path and its permissions."
        ) from None
    try:
        _check_stat(os.fstat(fd), p, kind, max_bytes)
    except BaseException:
        os.close(fd)
        raise
    return os.fdopen(fd, "rb")


def read_input_bytes(path: str | os.PathLike, kind: str = "file", *, max_bytes: int | None = None) -> bytes:
    """The whole content of a checked input file (see :func:`open_input`), at most its size limit."""
    limit = _limit(kind, max_bytes)
    with open_input(path, kind, max_bytes=max_bytes) as fh:
        try:
            data = fh.read(limit + 1)
        except PermissionError:
            raise _permission(kind, Path(path)) from None
        except OSError as exc:
            raise _refuse(
                kind,
                Path(path),
                f"reading it failed ({exc.strerror or exc})",
                "check the disk, or copy the file somewhere else and pass the copy.",
            ) from None
    if len(data) > limit:  # grew since the check
        raise _refuse(
            kind,
            Path(path),
            f"the file is larger than the {_size(limit)} limit for a {kind}",
            "check that this is the right file.",
        )
    return data


def read_input_text(
    path: str | os.PathLike, kind: str = "file", *, max_bytes: int | None = None, encoding: str = "utf-8"
) -> str:
    """:func:`read_input_bytes` decoded; undecodable bytes are one :class:`NRPInputError` with the fix."""
    data = read_input_bytes(path, kind, max_bytes=max_bytes)
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as exc:
        name = encoding.upper().removesuffix("-SIG")
        raise _refuse(
            kind,
            Path(path),
            f"it is not {name} text (byte {exc.start} is {data[exc.start : exc.start + 1]!r})",
            f"save the {kind} as {name} text (or check that this is the right file).",
        ) from None

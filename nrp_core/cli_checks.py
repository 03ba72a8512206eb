"""Checks of command-line input made before any work starts.

Two kinds: argparse ``type=`` helpers for numeric options (finite, in range; a bad value
is a usage error, exit 2, one ``error:`` line naming the option, its range and the fix),
and :func:`check_output_path`, which every command that writes files calls on its output
paths before loading anything (writable folder, not a folder, not under /proc, /sys or
/dev, no regular file used as a folder, an extension the writer knows).
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
from pathlib import Path
from typing import Callable, Iterable

from nrp_core.errors import NRPInputError

#: Folders of the kernel's pseudo-filesystems: nothing nrp writes belongs there.
SPECIAL_ROOTS = (Path("/proc"), Path("/sys"), Path("/dev"))

#: Extensions of the mesh formats :func:`nrp_core.mesh.save_mesh` writes with vertex colours.
MESH_OUTPUT_SUFFIXES = (".ply", ".obj", ".off", ".glb")


def _range_text(lo: float | None, hi: float | None, lo_open: bool, hi_open: bool) -> str:
    """``'> 0 and <= 1'``-style text of an allowed range (``lo``/``hi`` None: unbounded)."""
    parts = []
    if lo is not None:
        parts.append(f"{'>' if lo_open else '>='} {lo:g}")
    if hi is not None:
        parts.append(f"{'<' if hi_open else '<='} {hi:g}")
    return " and ".join(parts) if parts else "finite"


def finite_float(
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    example: float | None = None,
) -> Callable[[str], float]:
    """An argparse ``type`` that accepts a finite float in the range ``lo``..``hi``.

    ``lo_open``/``hi_open`` exclude the bound itself; ``example`` (a valid value) goes into
    the fix. The returned callable maps the option's text to ``float`` or raises
    :class:`argparse.ArgumentTypeError` (argparse then names the option).
    """
    rng = _range_text(lo, hi, lo_open, hi_open)
    fix = "Fix: pass a number in that range" + (f", e.g. {example:g}" if example is not None else "") + "."

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"'{text}' is not a number (allowed: {rng}). {fix}") from None
        bad = (
            not math.isfinite(value)
            or (lo is not None and (value <= lo if lo_open else value < lo))
            or (hi is not None and (value >= hi if hi_open else value > hi))
        )
        if bad:
            raise argparse.ArgumentTypeError(f"must be a finite number {rng}, got '{text}'. {fix}")
        return value

    parse.__name__ = "number"
    return parse


def int_range(lo: int | None = None, hi: int | None = None, *, example: int | None = None) -> Callable[[str], int]:
    """An argparse ``type`` that accepts an integer in ``[lo, hi]`` (None: unbounded)."""
    rng = _range_text(lo, hi, False, False)
    fix = "Fix: pass a whole number in that range" + (f", e.g. {example}" if example is not None else "") + "."

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"'{text}' is not a whole number (allowed: {rng}). {fix}") from None
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            raise argparse.ArgumentTypeError(f"must be a whole number {rng}, got '{text}'. {fix}")
        return value

    parse.__name__ = "integer"
    return parse


def positive_int(minimum: int = 1, maximum: int | None = None, *, example: int | None = None) -> Callable[[str], int]:
    """An argparse ``type``: an integer ``>= minimum`` (and ``<= maximum`` when given)."""
    return int_range(minimum, maximum, example=example)


def _under_special_root(path: Path) -> Path | None:
    """The pseudo-filesystem root (``/proc``, ``/sys``, ``/dev``) that ``path`` lies under, or None."""
    resolved = Path(os.path.abspath(path))
    with_links = Path(os.path.realpath(path))
    for root in SPECIAL_ROOTS:
        if any(p == root or root in p.parents for p in (resolved, with_links)):
            return root
    return None


def _nearest_existing(path: Path) -> Path:
    """``path`` itself or its closest ancestor that exists (``lexists``: broken links count)."""
    p = Path(os.path.abspath(path))
    while not os.path.lexists(p) and p != p.parent:
        p = p.parent
    return p


def _can_write_in(folder: Path) -> bool:
    """Whether a file can be created in the existing ``folder`` (tried: also catches
    read-only filesystems and runs as root, where ``os.access`` says yes)."""
    if not os.access(folder, os.W_OK | os.X_OK):
        return False
    try:
        fd, name = tempfile.mkstemp(prefix=".nrp-write-check.", dir=folder)
    except OSError:
        return False
    os.close(fd)
    os.unlink(name)
    return True


def _fail(option: str, path: str, problem: str, fix: str) -> None:
    raise NRPInputError(f"{option} '{path}': {problem}. Fix: {fix}.")


def check_output_path(
    path: str | os.PathLike,
    suffixes: Iterable[str] | None = None,
    *,
    option: str = "-o",
    folder: bool = False,
    example: str | None = None,
) -> Path:
    """Check an output path before any work starts; return it as a :class:`Path`.

    ``suffixes``: the extensions the writer knows (lower case, with the dot; None: any);
    ``folder=True``: the path names an output folder (created later) instead of a file.
    ``option`` and ``example`` (a valid value) go into the message. Refused, each with one
    :class:`NRPInputError` naming the problem and the fix: an empty path, a path under
    /proc, /sys or /dev, an existing folder given as a file (or an existing file given as
    a folder), an existing regular file used as a folder on the way, a folder that cannot
    be created or written, an extension the writer does not know. Nothing is created.
    """
    text = os.fspath(path)
    p = Path(text)
    eg = f", e.g. {option} {example}" if example else ""
    if not text.strip():
        _fail(option, text, "the path is empty", f"name the output{eg}")
    root = _under_special_root(p)
    if root is not None:
        _fail(
            option,
            text,
            f"lies under {root}, a system folder where no file can be written",
            f"write to a folder of your own{eg}",
        )
    if folder:
        if p.exists() and not p.is_dir():
            _fail(option, text, "exists and is not a folder", "pass a folder path (it is created when missing)")
    else:
        if p.is_dir():
            _fail(option, text, "is a folder, not a file", f"name a file inside it{eg}")
        if suffixes is not None:
            known = tuple(s.lower() for s in suffixes)
            if p.suffix.lower() not in known:
                what = f"has the extension '{p.suffix}'" if p.suffix else "has no extension"
                _fail(
                    option,
                    text,
                    f"{what}; this output is written as {' or '.join(known)}",
                    f"end the name in {known[0]}{eg}",
                )
    anchor = _nearest_existing(p if folder else p.parent)
    if not anchor.is_dir():
        kind = "a file" if anchor.is_file() else "not a folder"
        _fail(
            option,
            text,
            f"'{anchor}' is {kind}, so it cannot hold the output",
            "choose a path whose folders are folders (or remove that file)",
        )
    if not _can_write_in(anchor):
        _fail(
            option,
            text,
            f"the folder '{anchor}' is not writable",
            "choose a folder you can write to, or change its permissions",
        )
    return p


def json_safe(obj, where: str = "") -> tuple[object, list[str]]:
    """``obj`` with every non-finite float replaced by None, and the places replaced.

    Walks dicts, lists, tuples and numpy scalars/arrays (arrays become lists). Returns
    ``(clean, paths)``: ``paths`` names each replaced value as ``key.sub[3]``-style text,
    so a caller can flag them; ``json.dumps(clean, allow_nan=False)`` then never fails
    on NaN and the output never holds a bare ``NaN``/``Infinity``.
    """
    import numpy as np

    if isinstance(obj, dict):
        out, bad = {}, []
        for k, v in obj.items():
            out[k], b = json_safe(v, f"{where}.{k}" if where else str(k))
            bad += b
        return out, bad
    if isinstance(obj, (list, tuple)):
        out, bad = [], []
        for i, v in enumerate(obj):
            c, b = json_safe(v, f"{where}[{i}]")
            out.append(c)
            bad += b
        return out, bad
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist(), where)
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None, [where or "value"]
    return obj, []


def flag_non_finite(result: dict) -> dict:
    """``result`` made JSON-safe (:func:`json_safe`); a ``warnings`` entry names what was not finite."""
    clean, bad = json_safe(result)
    if bad:
        shown = ", ".join(bad[:5]) + (f" and {len(bad) - 5} more" if len(bad) > 5 else "")
        clean.setdefault("warnings", []).append(f"not a finite number, reported as null: {shown}")
    return clean

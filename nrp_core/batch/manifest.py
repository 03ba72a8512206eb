"""Batch jobs: what to match, read from a manifest file or a folder of scans.

A :class:`Job` names a SOURCE mesh (whose vertices the map covers), a TARGET mesh, a
matching ``mode`` and solver ``options``. Its ``key`` is a SHA-256 over the *contents*
of both input files, the mode and the options: a finished result is reused only while
its key matches, so an edited scan is matched again, a moved folder is not.

Manifest formats (paths relative to the manifest's folder):

- CSV (comma or tab separated) with a header naming ``source,target`` (or ``scan,model``:
  the scan is the source, the model the target: a reference mesh, or a trained model file
  ``.npz`` from ``nrp train``, then the job is a learned prediction) and optionally ``mode``, ``id`` and
  ``options`` (a JSON object); without a header the columns are ``source,target[,mode]``.
- JSON lines (``.jsonl`` / ``.ndjson``, or any file whose first record starts with ``{``):
  one object per line with the same keys; ``options`` is an object.

Blank lines and lines starting with ``#`` are skipped. A malformed line does not stop the
batch: it becomes a job whose ``problem`` says what is wrong, reported as an error row. So
are a line holding a NUL byte, a JSON line nested deeper than :data:`MAX_JSON_DEPTH`, and
(:func:`check_job_inputs`, before anything is hashed) a row naming a file that is missing,
a folder, a FIFO or device, unreadable or too large (:mod:`nrp_core.input_files`).
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

from nrp_core.errors import NRPInputError
from nrp_core.input_files import check_input_file, read_input_text
from nrp_core.modes import BATCH_MODES as MODES

#: Mesh file suffixes a folder scan picks up (what :func:`nrp_core.mesh.load_shape` reads).
MESH_SUFFIXES = (".ply", ".obj", ".off", ".stl", ".glb", ".gltf")

#: A target with this suffix is a trained model (``nrp train``), not a mesh: the job runs
#: ``nrp predict`` (mode ``learned``; ``auto`` picks it from the suffix).
MODEL_SUFFIX = ".npz"
#: Bump when the meaning of a job key changes (old results are then recomputed).
KEY_VERSION = 1
#: Deepest nesting of brackets a JSON manifest line may have (a job record needs 2 or 3).
MAX_JSON_DEPTH = 64


@dataclass
class Job:
    """One pair to match. ``source``/``target`` are absolute paths (str); ``options`` a JSON-able
    dict passed to :func:`nrp_core.match.match_shapes`; ``problem`` is set (and nothing runs)
    when the manifest line itself is invalid; ``line`` is the manifest line number (1-based, 0 if
    not from a manifest); ``key`` is filled by :func:`assign_keys`."""

    job_id: str
    source: str
    target: str
    mode: str = "auto"
    options: dict[str, Any] = field(default_factory=dict)
    line: int = 0
    problem: str = ""
    key: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {
            "job_id": self.job_id,
            "source": self.source,
            "target": self.target,
            "mode": self.mode,
            "options": dict(self.options),
            "line": self.line,
            "key": self.key,
        }


_SAFE = re.compile(r"[^A-Za-z0-9._-]+")


def _stem(path: str) -> str:
    return Path(path).stem or "mesh"


def _safe_id(text: str) -> str:
    s = _SAFE.sub("_", text).strip("._")
    return s[:120] or "job"


def _resolve(value: str, base: Path) -> str:
    p = Path(os.path.expanduser(value.strip()))
    p = p if p.is_absolute() else base / p
    try:
        return str(p.resolve())
    except (OSError, RuntimeError, ValueError):  # a symlink loop, a NUL byte: check_job_inputs reports it
        return os.path.abspath(p)


def _job_from_record(rec: dict[str, Any], base: Path, line: int, defaults: dict[str, Any]) -> Job:
    """A :class:`Job` from one manifest record; a bad record yields a job with ``problem`` set."""
    src = rec.get("source", rec.get("scan"))
    tgt = rec.get("target", rec.get("model", rec.get("reference")))
    mode = rec.get("mode") or defaults.get("mode", "auto")
    opts = rec.get("options") or {}
    job_id = rec.get("id") or rec.get("job_id") or ""
    problems = []
    if not isinstance(src, str) or not src.strip():
        problems.append("no source (column 'source' or 'scan')")
    if not isinstance(tgt, str) or not tgt.strip():
        problems.append("no target (column 'target' or 'model')")
    if isinstance(opts, str):
        try:
            opts = _bounded_json(opts) if opts.strip() else {}
        except _TooDeep as exc:
            problems.append(f"options: {exc}")
            opts = {}
        except json.JSONDecodeError as exc:
            problems.append(f"options are not valid JSON ({exc.msg})")
            opts = {}
    if not isinstance(opts, dict):
        problems.append('options must be a JSON object such as {"k_final": 80}')
        opts = {}
    if not isinstance(mode, str) or mode not in MODES:
        problems.append(f"unknown mode {mode!r} (use one of {', '.join(MODES)})")
        mode = "auto"
    src_s = _resolve(src, base) if isinstance(src, str) and src.strip() else ""
    tgt_s = _resolve(tgt, base) if isinstance(tgt, str) and tgt.strip() else ""
    if not job_id:
        job_id = f"{_stem(src_s)}__{_stem(tgt_s)}" if src_s and tgt_s else f"line{line}"
    merged = {**defaults.get("options", {}), **opts}
    problem = ""
    if problems:
        problem = f"manifest line {line}: " + "; ".join(problems) + ". Fix: correct that line of the manifest."
    return Job(_safe_id(str(job_id)), src_s, tgt_s, mode, merged, line, problem)


def _looks_like_jsonl(path: Path, text: str) -> bool:
    if path.suffix.lower() in (".jsonl", ".ndjson", ".json"):
        return True
    for raw in text.splitlines():
        s = raw.strip()
        if s and not s.startswith("#"):
            return s.startswith("{")
    return False


def _json_depth(s: str) -> int:
    """Deepest nesting of ``[``/``{`` in JSON text ``s``, brackets inside strings ignored."""
    depth = deepest = 0
    in_str = escaped = False
    for ch in s:
        if in_str:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_str = False
        elif ch == '"':
            in_str = True
        elif ch in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in "]}":
            depth -= 1
    return deepest


class _TooDeep(ValueError):
    """A JSON text nested deeper than :data:`MAX_JSON_DEPTH`."""


def _bounded_json(s: str) -> Any:
    """``json.loads(s)`` after a nesting check, so hostile input gives :class:`_TooDeep`, not RecursionError.

    Raises ``json.JSONDecodeError`` for invalid JSON as ``json.loads`` does.
    """
    if s.count("[") + s.count("{") > MAX_JSON_DEPTH and _json_depth(s) > MAX_JSON_DEPTH:
        raise _TooDeep(f"JSON nested more than {MAX_JSON_DEPTH} levels deep")
    try:
        return json.loads(s)
    except RecursionError:  # belt and braces: the depth check should make this unreachable
        raise _TooDeep("JSON nested too deeply") from None


def _nul_problem(i: int) -> str:
    return (
        f"manifest line {i}: it holds a NUL byte (binary data, not text). Fix: correct that line of the "
        "manifest (or check that the manifest is the right file)."
    )


def _parse_jsonl(text: str, base: Path, defaults: dict[str, Any]) -> list[Job]:
    jobs = []
    for i, raw in enumerate(text.splitlines(), start=1):
        s = raw.strip()
        if not s or s.startswith("#"):
            continue
        if "\x00" in s:
            jobs.append(Job(f"line{i}", "", "", line=i, problem=_nul_problem(i)))
            continue
        try:
            rec = _bounded_json(s)
        except _TooDeep as exc:
            jobs.append(
                Job(
                    f"line{i}",
                    "",
                    "",
                    line=i,
                    problem=f"manifest line {i}: {exc}. Fix: write one flat JSON "
                    'object per line, e.g. {"source": "a.ply", "target": "b.ply"}.',
                )
            )
            continue
        except json.JSONDecodeError as exc:
            jobs.append(
                Job(
                    f"line{i}",
                    "",
                    "",
                    line=i,
                    problem=f"manifest line {i}: not valid JSON ({exc.msg}). "
                    'Fix: write one JSON object per line, e.g. {"source": "a.ply", "target": "b.ply"}.',
                )
            )
            continue
        if not isinstance(rec, dict):
            jobs.append(
                Job(
                    f"line{i}",
                    "",
                    "",
                    line=i,
                    problem=f'manifest line {i}: expected a JSON object. Fix: write {{"source": ..., "target": ...}}.',
                )
            )
            continue
        jobs.append(_job_from_record(rec, base, i, defaults))
    return jobs


_HEADER_NAMES = {"source", "target", "scan", "model", "reference", "mode", "id", "job_id", "options"}


def _parse_csv(text: str, base: Path, defaults: dict[str, Any]) -> list[Job]:
    lines = [
        (i, raw) for i, raw in enumerate(text.splitlines(), start=1) if raw.strip() and not raw.lstrip().startswith("#")
    ]
    if not lines:
        return []
    delim = "\t" if "\t" in lines[0][1] else ","
    jobs = [Job(f"line{i}", "", "", line=i, problem=_nul_problem(i)) for i, raw in lines if "\x00" in raw]
    lines = [(i, raw) for i, raw in lines if "\x00" not in raw]
    if not lines:
        return jobs
    rows = []
    for i, raw in lines:
        try:
            rows.append((i, next(csv.reader(io.StringIO(raw), delimiter=delim, skipinitialspace=True))))
        except csv.Error as exc:
            jobs.append(
                Job(
                    f"line{i}",
                    "",
                    "",
                    line=i,
                    problem=f"manifest line {i}: not a CSV row ({exc}). Fix: correct that line of the manifest.",
                )
            )
    if not rows:
        return jobs
    first = [c.strip().lower() for c in rows[0][1]]
    if first and set(first) <= _HEADER_NAMES and ({"source", "scan"} & set(first)):
        header, rows = first, rows[1:]
    else:
        header = ["source", "target", "mode"]
    for i, cells in rows:
        if len(cells) > len(header):
            jobs.append(
                Job(
                    f"line{i}",
                    "",
                    "",
                    line=i,
                    problem=f"manifest line {i}: {len(cells)} columns, the header has "
                    f"{len(header)}. Fix: quote cells that contain '{delim}' (e.g. the options JSON).",
                )
            )
            continue
        rec = {h: c.strip() for h, c in zip(header, cells) if c.strip()}
        jobs.append(_job_from_record(rec, base, i, defaults))
    return sorted(jobs, key=lambda j: j.line)


def read_manifest(path: str | os.PathLike, *, mode: str = "auto", options: dict[str, Any] | None = None) -> list[Job]:
    """Jobs from a CSV or JSON-lines manifest (see the module docstring).

    ``mode`` and ``options`` are defaults for lines that do not give their own (a line's
    options are merged over them). Raises :class:`NRPInputError` only when the manifest
    itself cannot be read; bad lines become jobs with ``problem`` set.
    """
    p = Path(path)
    text = read_input_text(p, "manifest", encoding="utf-8-sig")
    defaults = {"mode": mode, "options": dict(options or {})}
    base = p.resolve().parent
    jobs = _parse_jsonl(text, base, defaults) if _looks_like_jsonl(p, text) else _parse_csv(text, base, defaults)
    if not jobs:
        raise NRPInputError(f"manifest '{p}' lists no jobs. Fix: add one 'source,target' line per pair.")
    return unique_ids(jobs)


def folder_jobs(
    reference: str | os.PathLike,
    folder: str | os.PathLike,
    *,
    mode: str = "auto",
    options: dict[str, Any] | None = None,
    pattern: str = "*",
) -> list[Job]:
    """One job per mesh file in ``folder`` (sorted by name, not recursive): scan -> ``reference``.

    Files whose suffix is not a mesh format (:data:`MESH_SUFFIXES`) are ignored; the
    reference itself is skipped if it lies in the folder.
    """
    ref = Path(reference).expanduser().resolve()
    d = Path(folder).expanduser()
    if not d.is_dir():
        raise NRPInputError(f"scan folder '{d}' does not exist. Fix: pass the folder that holds the scans.")
    if mode not in MODES:
        raise NRPInputError(f"unknown mode '{mode}'. Fix: use one of {', '.join(MODES)}.")
    scans = sorted(p.resolve() for p in d.glob(pattern) if p.is_file() and p.suffix.lower() in MESH_SUFFIXES)
    scans = [s for s in scans if s != ref]
    if not scans:
        raise NRPInputError(
            f"no mesh files ({', '.join(MESH_SUFFIXES)}) in '{d}'. Fix: check the folder and --pattern."
        )
    jobs = [Job(_safe_id(f"{s.stem}__{ref.stem}"), str(s), str(ref), mode, dict(options or {})) for s in scans]
    return unique_ids(jobs)


def unique_ids(jobs: list[Job]) -> list[Job]:
    """Make job ids unique in order: the second ``a__b`` becomes ``a__b-2`` and so on (in place)."""
    used: set[str] = set()
    for job in jobs:
        if job.job_id in used:
            n = 2
            while f"{job.job_id}-{n}" in used:
                n += 1
            job.job_id = f"{job.job_id}-{n}"
        used.add(job.job_id)
    return jobs


def check_job_inputs(jobs: Iterable[Job]) -> None:
    """Give every job whose source or target cannot be read a ``problem`` (in place), reading no file.

    Uses :func:`nrp_core.input_files.check_input_file` on both paths (a target ending in
    :data:`MODEL_SUFFIX` is checked as a model file): a missing file, a folder, a FIFO or
    device (which :func:`file_digest` would otherwise block on), an unreadable or too large
    file becomes an error row of the batch instead of a job that runs or hangs.
    """
    memo: dict[tuple[str, str], str] = {}
    for job in jobs:
        if job.problem:
            continue
        found = []
        for role, path in (("source", job.source), ("target", job.target)):
            kind = "model" if role == "target" and path.lower().endswith(MODEL_SUFFIX) else "mesh"
            if (path, kind) not in memo:
                try:
                    check_input_file(path, kind)
                    memo[(path, kind)] = ""
                except NRPInputError as exc:
                    memo[(path, kind)] = str(exc)
            if memo[(path, kind)]:
                found.append(f"{role}: {memo[(path, kind)]}")
        if found:
            where = f"manifest line {job.line}" if job.line else f"job '{job.job_id}'"
            job.problem = f"{where}: " + " ".join(found)


def file_digest(path: str, memo: dict[str, str]) -> str:
    """SHA-256 of a file's bytes (memoised by path for this call); ``missing`` / ``unreadable``."""
    if path in memo:
        return memo[path]
    try:
        check_input_file(path)  # never open a FIFO or device: it would block or never end
    except NRPInputError:
        memo[path] = "unreadable" if os.path.lexists(path) else "missing"
        return memo[path]
    try:
        h = hashlib.sha256()
        with open(path, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
        out = h.hexdigest()
    except FileNotFoundError:
        out = "missing"
    except OSError:
        out = "unreadable"
    memo[path] = out
    return out


def assign_keys(jobs: Iterable[Job]) -> None:
    """Set each job's ``key`` from its inputs' contents, mode and options (in place)."""
    memo: dict[str, str] = {}
    for job in jobs:
        payload = {
            "v": KEY_VERSION,
            "source": file_digest(job.source, memo) if job.source else "",
            "target": file_digest(job.target, memo) if job.target else "",
            "mode": job.mode,
            "options": job.options,
            "problem": job.problem,
        }
        job.key = hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()

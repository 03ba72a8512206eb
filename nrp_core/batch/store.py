"""The output folder of a batch: map files, error records, ``summary.csv``, a lock.

Layout of ``DIR``::

    maps/<job_id>.npz      one map file per finished job (the map-file contract, atomic);
                           meta['batch'] records the job key, timings and attempts
    errors/<job_id>.json   the last failure of a job (removed when the job succeeds)
    summary.csv            one row per job of the manifest (rewritten atomically)
    .lock                  held (flock) while a batch runs on DIR

A job is *finished* when its map file loads and carries the job's key. Everything is
written with :mod:`nrp_core.fileio` (temporary file + rename), so a killed batch leaves
complete files or none; leftover temporary files of a killed run are removed at start.
"""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path
from typing import Any

from nrp_core.batch.manifest import Job
from nrp_core.errors import NRPInputError
from nrp_core.fileio import atomic_write_text
from nrp_core.maps import Map

SUMMARY_COLUMNS = [
    "job_id",
    "status",
    "reused",
    "message",
    "source",
    "target",
    "mode_requested",
    "mode",
    "attempts",
    "load_s",
    "match_s",
    "total_s",
    "matched_fraction",
    "mean_confidence",
    "n_source",
    "worker",
    "map_file",
]


class OutputDir:
    """The output folder ``root`` of one batch (see the module docstring)."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)
        self.maps = self.root / "maps"
        self.errors = self.root / "errors"
        self._lock_fh = None

    # -- locking and clean-up -------------------------------------------------
    def open(self) -> None:
        """Create the folders, take the lock, remove temporary files a killed run left."""
        try:
            self.maps.mkdir(parents=True, exist_ok=True)
            self.errors.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise NRPInputError(
                f"cannot create the output folder '{self.root}' ({exc}). Fix: pass a writable -o DIR."
            ) from None
        self._lock_fh = open(self.root / ".lock", "a+")
        try:
            import fcntl

            fcntl.flock(self._lock_fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except ImportError:  # Windows: no flock; one batch per folder is then the user's job
            pass
        except OSError:
            self._lock_fh.close()
            self._lock_fh = None
            raise NRPInputError(
                f"another 'nrp batch' is writing to '{self.root}'. Fix: wait for it to finish, "
                "or pass a different -o DIR."
            ) from None
        for folder in (self.root, self.maps, self.errors):
            for tmp in folder.glob(".*.tmp*"):
                try:
                    tmp.unlink()
                except OSError:
                    pass

    def close(self) -> None:
        if self._lock_fh is not None:
            self._lock_fh.close()
            self._lock_fh = None

    # -- per job -------------------------------------------------------------
    def map_path(self, job: Job) -> Path:
        return self.maps / f"{job.job_id}.npz"

    def finished(self, job: Job) -> Map | None:
        """The job's map when a finished result with the job's key exists, else None."""
        p = self.map_path(job)
        if not p.is_file():
            return None
        try:
            m = Map.load(p)
        except NRPInputError:
            return None
        return m if (m.meta.get("batch") or {}).get("key") == job.key else None

    def write_result(self, job: Job, m: Map, info: dict[str, Any]) -> None:
        """Save ``m`` atomically with ``meta['batch'] = info`` and clear the job's error record."""
        m.meta = dict(m.meta)
        m.meta["batch"] = {
            **info,
            "key": job.key,
            "job_id": job.job_id,
            "source_path": job.source,
            "target_path": job.target,
            "options": job.options,
        }
        m.save(self.map_path(job))
        try:
            (self.errors / f"{job.job_id}.json").unlink()
        except FileNotFoundError:
            pass

    def write_error(self, job: Job, info: dict[str, Any]) -> None:
        atomic_write_text(
            self.errors / f"{job.job_id}.json",
            json.dumps({**info, "key": job.key, "job_id": job.job_id}, indent=1, default=str),
        )

    def last_error(self, job: Job) -> dict[str, Any] | None:
        try:
            rec = json.loads((self.errors / f"{job.job_id}.json").read_text())
        except (OSError, ValueError):
            return None
        return rec if rec.get("key") == job.key else None

    # -- summary --------------------------------------------------------------
    def row(self, job: Job, m: Map | None, reused: bool) -> dict[str, Any]:
        """One summary row: from the finished map, else from the error record, else 'not_run'."""
        base = {
            "job_id": job.job_id,
            "source": job.source,
            "target": job.target,
            "mode_requested": job.mode,
            "reused": int(reused),
        }
        if m is not None:
            b = m.meta.get("batch") or {}
            return {
                **base,
                "status": "ok",
                "message": b.get("message", ""),
                "mode": m.meta.get("mode", ""),
                "attempts": b.get("attempts", 1),
                "load_s": _f(b.get("load_s")),
                "match_s": _f(b.get("match_s")),
                "total_s": _f(b.get("total_s")),
                "matched_fraction": f"{m.matched_fraction:.6f}",
                "mean_confidence": f"{m.mean_confidence:.6f}",
                "n_source": m.n_source,
                "worker": b.get("worker", ""),
                "map_file": str(self.map_path(job).relative_to(self.root)),
            }
        err = self.last_error(job)
        if err is not None:
            return {
                **base,
                "status": "error",
                "message": err.get("message", ""),
                "attempts": err.get("attempts", 1),
                "load_s": _f(err.get("load_s")),
                "match_s": _f(err.get("match_s")),
                "total_s": _f(err.get("total_s")),
                "worker": err.get("worker", ""),
            }
        return {
            **base,
            "status": "not_run",
            "message": "not run yet (interrupted). Fix: run the same nrp batch command again.",
        }

    def write_summary(self, rows: list[dict[str, Any]]) -> Path:
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=SUMMARY_COLUMNS, extrasaction="ignore", lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in SUMMARY_COLUMNS})
        path = self.root / "summary.csv"
        atomic_write_text(path, buf.getvalue())
        return path


def _f(x: Any) -> str:
    return "" if x is None or x == "" else f"{float(x):.4f}"


def read_summary(path: str | os.PathLike) -> list[dict[str, str]]:
    """Rows of a ``summary.csv`` as dicts of strings."""
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))

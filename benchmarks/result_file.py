"""What every benchmark result file records beside its figures, and how it is written."""

from __future__ import annotations

import json
import os
import platform
import sys
from pathlib import Path


def run_context(modules: tuple[str, ...] = ("numpy", "scipy", "igl", "trimesh")) -> dict:
    """``{"machine", "versions", "command"}``: platform, CPU count and load average at the
    end of the run; the versions of ``modules``; the command line that ran the benchmark."""
    return {
        "machine": {"platform": platform.platform(), "cpu_count": os.cpu_count(), "load_average_end": os.getloadavg()},
        "versions": {m: getattr(__import__(m), "__version__", "?") for m in modules},
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
    }


def write_result(path: str | Path, doc: dict) -> None:
    """``doc`` as indented JSON at ``path`` (its folder made when missing)."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(doc, indent=1))

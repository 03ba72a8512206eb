"""Regression harness: the maps of a frozen set of cases, hashed, so a refactoring can prove it
changed nothing.

Run::

    .venv/bin/python benchmarks/regression.py --record   # write benchmarks/results/regression.json
    .venv/bin/python benchmarks/regression.py            # recompute and compare (exit 1 on a change)
    .venv/bin/python benchmarks/regression.py --only faust  # a subset (case names containing it)

The frozen set: 10 FAUST_r, 5 TOSCA_r and 3 PFARM pairs (evenly spaced through each set's pair
list; skipped when the shared data is absent, found as in the tests: ``$NRP_DATA_DIR`` or
``../shared/data``), and the bundled sample scenes in every mode: full, partial, partial to
partial, auto, parts and puzzle.

Each case's result is reduced to its arrays (the map's targets, confidences, extras and top-k;
the parts' maps, indices and scores; the puzzle's labels, confidences and pair maps), and each
array to ``dtype``, ``shape`` and the SHA-256 of its bytes. Timings are not part of a result.
The arrays themselves are written to ``--arrays`` (default: a folder under the temporary
directory) so that, on a mismatch, the report can say how many entries changed and by how much.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from nrp_core.datasets import dataset_pairs, find_shared_data  # noqa: E402
from nrp_core.maps import Map  # noqa: E402
from nrp_core.match import match_shapes  # noqa: E402
from nrp_core.mesh import load_shape  # noqa: E402

SAMPLES = REPO / "sample_scenes" / "data"
RESULT = REPO / "benchmarks" / "results" / "regression.json"
SKIP_KEYS = {"timings", "timing", "seconds", "elapsed"}

Case = tuple[str, Callable[[], Any]]


def _evenly(items: list, n: int) -> list:
    """``n`` items spread evenly through ``items`` (the first always included)."""
    if len(items) <= n:
        return list(items)
    idx = np.linspace(0, len(items) - 1, n).round().astype(int)
    return [items[i] for i in idx]


def _arrays(obj: Any, prefix: str = "") -> dict[str, np.ndarray]:
    """Every numpy array reachable from ``obj`` (dataclass fields, dicts, lists), by dotted name."""
    out: dict[str, np.ndarray] = {}
    if isinstance(obj, np.ndarray):
        out[prefix or "value"] = obj
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            if f.name not in SKIP_KEYS:
                out.update(_arrays(getattr(obj, f.name), f"{prefix}{f.name}."))
    elif isinstance(obj, dict):
        for k in sorted(obj, key=str):
            if str(k) not in SKIP_KEYS:
                out.update(_arrays(obj[k], f"{prefix}{k}."))
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            out.update(_arrays(v, f"{prefix}{i}."))
    return {k.rstrip("."): v for k, v in out.items()}


def _digest(a: np.ndarray) -> dict:
    a = np.ascontiguousarray(a)
    return {"dtype": str(a.dtype), "shape": list(a.shape), "sha256": hashlib.sha256(a.tobytes()).hexdigest()}


def _sample_cases() -> list[Case]:
    from nrp_core.parts import find_parts
    from nrp_core.puzzle.solve import solve_puzzle

    def shape(rel: str):
        return load_shape(SAMPLES / rel)

    def match(src: str, tgt: str, mode: str) -> Callable[[], Map]:
        return lambda: match_shapes(shape(src), shape(tgt), mode)

    pieces = sorted((SAMPLES / "puzzle").glob("Puzzle_piece*.ply"))
    return [
        ("samples:full:creature0->1", match("creature/Creature_pose0.ply", "creature/Creature_pose1.ply", "full")),
        ("samples:full:hand0->1", match("hand/Hand_pose0.ply", "hand/Hand_pose1.ply", "full")),
        (
            "samples:partial:creature_cut->1",
            match("creature/Creature_pose1_partial_cut.ply", "creature/Creature_pose1.ply", "partial"),
        ),
        (
            "samples:partial2partial:scan_a->scan_b",
            match("creature/Creature_pose1_scan_a.ply", "creature/Creature_pose1_scan_b.ply", "partial2partial"),
        ),
        ("samples:auto:hand_cut->0", match("hand/Hand_pose2_partial_cut.ply", "hand/Hand_pose0.ply", "auto")),
        (
            "samples:parts:leg->legs_scene",
            lambda: find_parts(shape("creature/Creature_leg_query.ply"), shape("creature/Creature_legs_scene.ply"), 4),
        ),
        (
            "samples:parts:finger->hand1_auto_k",
            lambda: find_parts(shape("hand/Hand_finger_query.ply"), shape("hand/Hand_pose1.ply"), None),
        ),
        ("samples:puzzle:pieces", lambda: solve_puzzle([load_shape(p) for p in pieces])),
    ]


def _data_cases(data: Path) -> list[Case]:
    plan = (("faust", 10, "full"), ("tosca", 5, "full"), ("pfarm", 3, "partial"))
    cases: list[Case] = []
    for name, n, mode in plan:
        for pair in _evenly(dataset_pairs(data, name), n):
            cases.append(
                (
                    f"{name}:{mode}:{pair.name}",
                    lambda p=pair, m=mode: match_shapes(load_shape(p.source), load_shape(p.target), m),
                )
            )
    return cases


def all_cases() -> list[Case]:
    data = find_shared_data()
    return _data_cases(data) + _sample_cases() if data is not None else _sample_cases()


def _difference(old: np.ndarray, new: np.ndarray) -> str:
    """How many entries of two same-shape arrays differ, and by how much at most."""
    diff = old != new
    text = f"; {int(diff.sum())} of {old.size} entries differ"
    if np.issubdtype(old.dtype, np.number) and diff.any():
        text += f", max |diff| {float(np.max(np.abs(old.astype(np.float64) - new.astype(np.float64)))):.3g}"
    return text


def _compare(name: str, arrays: dict[str, np.ndarray], now: dict, before: dict, store: Path) -> list[str]:
    """Lines describing how ``now`` differs from ``before`` (empty when bit-identical); the
    recorded arrays in ``store`` (when there) say by how much."""
    changed = [k for k in now if k in before and now[k] != before[k]]
    old_file = store / f"{_slug(name)}.npz"
    old: dict[str, np.ndarray] = {}
    if changed and old_file.is_file():
        with np.load(old_file, allow_pickle=False) as z:
            old = {k: z[k] for k in changed if k in z.files}
    lines = []
    for key in sorted(set(now) | set(before)):
        if key not in before:
            lines.append(f"  {key}: new array {now[key]['dtype']}{now[key]['shape']}")
        elif key not in now:
            lines.append(f"  {key}: array gone")
        elif key in changed:
            detail = _difference(old[key], arrays[key]) if key in old and old[key].shape == arrays[key].shape else ""
            lines.append(
                f"  {key}: changed ({before[key]['dtype']}{before[key]['shape']} -> "
                f"{now[key]['dtype']}{now[key]['shape']}{detail})"
            )
    return lines


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--record", action="store_true", help=f"write the reference hashes to {RESULT.relative_to(REPO)}")
    ap.add_argument("--only", default="", help="run the cases whose name contains this text")
    ap.add_argument(
        "--arrays",
        type=Path,
        default=Path(tempfile.gettempdir()) / "nrp_regression_arrays",
        help="folder for the recorded arrays (used to describe a mismatch)",
    )
    args = ap.parse_args(argv)

    reference = json.loads(RESULT.read_text()) if RESULT.is_file() else {"cases": {}}
    cases = [c for c in all_cases() if args.only in c[0]]
    args.arrays.mkdir(parents=True, exist_ok=True)
    results: dict[str, dict] = {}
    changed = 0
    for name, run in cases:
        t = time.perf_counter()
        arrays = _arrays(run())
        digests = {k: _digest(v) for k, v in arrays.items()}
        results[name] = digests
        seconds = time.perf_counter() - t
        if args.record:
            np.savez(args.arrays / f"{_slug(name)}.npz", **arrays)
            print(f"recorded {name} ({len(digests)} arrays, {seconds:.1f} s)", flush=True)
            continue
        before = reference["cases"].get(name)
        if before is None:
            print(f"NEW      {name} (not in the reference; run --record)", flush=True)
            changed += 1
            continue
        diff = _compare(name, arrays, digests, before, args.arrays)
        print(f"{'CHANGED ' if diff else 'same    '} {name} ({seconds:.1f} s)", flush=True)
        for line in diff:
            print(line)
        changed += bool(diff)
    if args.record:
        import scipy

        merged = reference["cases"] if args.only else {}
        merged.update(results)
        RESULT.parent.mkdir(parents=True, exist_ok=True)
        RESULT.write_text(
            json.dumps(
                {
                    "benchmark": "regression",
                    "machine": {
                        "platform": platform.platform(),
                        "python": platform.python_version(),
                        "cpu_count": os.cpu_count(),
                    },
                    "versions": {"numpy": np.__version__, "scipy": scipy.__version__},
                    "cases": dict(sorted(merged.items())),
                },
                indent=1,
            )
            + "\n"
        )
        print(f"wrote {RESULT.relative_to(REPO)} ({len(merged)} cases)")
        return 0
    print(f"{len(cases) - changed} of {len(cases)} cases bit-identical")
    return 1 if changed else 0


if __name__ == "__main__":
    raise SystemExit(main())

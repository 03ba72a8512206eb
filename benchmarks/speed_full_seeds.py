"""What the full matcher's geodesic seeds cost: the same FAUST_r pairs matched with and without them, same run.

For every ``--every``-th FAUST_r test pair, end to end (load, eigenbases with a cold cache,
descriptors, map, refinement) twice, alternating which goes first: ``match_shapes(...,
'full')`` as shipped (seeds on ambiguous pairs) and with ``geodesic_candidate='never'`` (the
session-7 matcher). Writes ``benchmarks/results/speed_full_seeds.json``: machine, versions,
per-pair times and errors, both medians and their ratio. One untimed match first (numba
compilation and imports would otherwise land on the first timed call).

    NRP_DATA_DIR=../shared/data .venv/bin/python benchmarks/speed_full_seeds.py --every 15
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from benchmarks.bench_pairwise import data_dir, versions  # noqa: E402
from nrp_core import datasets  # noqa: E402
from nrp_core.evaluate import evaluate_map  # noqa: E402
from nrp_core.match import match_shapes  # noqa: E402
from nrp_core.mesh import load_shape  # noqa: E402

VARIANTS = {"shipped": {}, "no_seeds": {"geodesic_candidate": "never"}}


def timed(pair, options: dict) -> tuple[float, float, str]:
    """``(seconds end to end, mean geodesic error per sqrt(area), chosen candidate kind)``, cold cache."""
    with tempfile.TemporaryDirectory() as cache:
        t0 = time.perf_counter()
        s, t = load_shape(pair.source), load_shape(pair.target)
        m = match_shapes(s, t, "full", options, cache=cache)
        seconds = time.perf_counter() - t0
    err = evaluate_map(m.target, pair.ground_truth(s.n_original), t)["mean_error"]
    return seconds, float(err), str((m.meta.get("chosen") or {}).get("w_orient"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--every", type=int, default=15)
    args = ap.parse_args()
    pairs = datasets.dataset_pairs(data_dir(), "faust")[:: args.every]
    timed(pairs[0], VARIANTS["shipped"])  # untimed: compiles the numba kernels, warms the imports
    rows = []
    t_start = time.perf_counter()
    for i, p in enumerate(pairs):
        order = list(VARIANTS) if i % 2 == 0 else list(VARIANTS)[::-1]
        row = {"pair": p.name}
        for name in order:
            sec, err, chosen = timed(p, VARIANTS[name])
            row.update({f"time_{name}_s": sec, f"error_{name}": err, f"chosen_{name}": chosen})
        rows.append(row)
        print(json.dumps(row), flush=True)
    med = {n: float(np.median([r[f"time_{n}_s"] for r in rows])) for n in VARIANTS}
    summary = {
        "n_pairs": len(rows),
        "every": args.every,
        **{f"median_time_{n}_s": med[n] for n in VARIANTS},
        "ratio_median_time_shipped_over_no_seeds": med["shipped"] / med["no_seeds"],
        **{f"mean_error_{n}": float(np.mean([r[f"error_{n}"] for r in rows])) for n in VARIANTS},
        "n_pairs_with_seeds_chosen": sum(r["chosen_shipped"] == "geodesic" for r in rows),
    }
    out = {
        "summary": summary,
        "pairs": rows,
        "wall_s": time.perf_counter() - t_start,
        "machine": {
            "platform": platform.platform(),
            "python": platform.python_version(),
            "cpu_count": os.cpu_count(),
            "load_average_at_end": list(os.getloadavg()),
        },
        "versions": versions(),
        "command": "benchmarks/speed_full_seeds.py " + " ".join(sys.argv[1:]),
    }
    dest = Path(__file__).resolve().parent / "results" / "speed_full_seeds.json"
    dest.write_text(json.dumps(out, indent=1))
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()

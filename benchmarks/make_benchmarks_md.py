"""Generate ``docs/benchmarks.md`` from the stored results in ``benchmarks/results/*.json``.

Run: ``.venv/bin/python benchmarks/make_benchmarks_md.py [--check]``

One section per result file, in the order of :data:`SECTIONS` (files not listed there
follow in alphabetical order): what the file measures and the script that writes it, the
machine and package versions it recorded, then its headline numbers as small tables (the
``summary`` block when there is one; otherwise the scalar fields, and per-size or per-run
blocks as one row each). Long per-pair lists stay in the JSON; the page says how many rows
they hold. The output depends only on the JSON files (sorted keys where the JSON has no
order of its own, fixed number formatting), so rerunning it on unchanged results gives the
same page. Strings that look like a machine's absolute path are replaced by ``(path)``.

``--check``: exit 1 (and write nothing) when ``docs/benchmarks.md`` is not what the current
JSON files generate.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
OUTPUT = ROOT / "docs" / "benchmarks.md"

#: Most rows of one key/value table and most columns of one row table.
MAX_ROWS = 40
MAX_COLUMNS = 10
#: Lists of dicts up to this length are shown as row tables; longer ones are only counted.
MAX_LIST_ROWS = 12
#: Keys shown in the "recorded on" line instead of in the tables.
META_KEYS = ("machine", "versions", "command", "benchmark", "git", "date_utc", "started_utc", "finished_utc")
#: Keys never shown (long time lines, curves, raw repeats).
SKIP_KEYS = {
    "timeline",
    "princeton",
    "runs_s",
    "baseline_s",
    "ours_s",
    "baseline_cpu_s",
    "ours_cpu_s",
    "loadavg_before",
    "loadavg_after",
    "sys_path_at_start",
    "modules",
    "traceback",
    "wheels",
}
#: Keys that look like headline numbers (preferred when a row table has too many columns).
HEADLINE = re.compile(r"(^|[._])(mean|median|max|ratio|fraction|tp|psnr|error|within|accuracy|n_vertices|vertices)")
_PATH = re.compile(r"(^|[\s'\"(=])/(work|home|tmp|Users|root)/|[A-Za-z]:\\")

#: ``file stem: (title, what it measures, script)``, in page order.
SECTIONS: dict[str, tuple[str, str, str]] = {
    "pairwise_faust_all": (
        "Full matching, FAUST_r (all 300 test pairs)",
        "Mean geodesic error x 100 per sqrt(target area) of nrp's full matcher on every FAUST_r "
        "test pair, beside nearest point, rigid ICP and pyFM (every 15th pair) in the same run; "
        "symmetric-aware error; median time per pair.",
        "benchmarks/bench_pairwise.py",
    ),
    "pairwise_faust": (
        "Full matching, FAUST_r (every 15th pair): speed",
        "The same measurement on 20 pairs, with end-to-end time per pair (cold eigenbasis cache) "
        "against pyFM in the same run.",
        "benchmarks/bench_pairwise.py",
    ),
    "pairwise_faust_nrp_only": (
        "Full matching, FAUST_r (every 30th pair, nrp only)",
        "A quick check of nrp alone on 10 pairs.",
        "benchmarks/bench_pairwise.py",
    ),
    "pairwise_tosca_all": (
        "Full matching, TOSCA_r (all 284 test pairs)",
        "Mean geodesic error x 100 per sqrt(target area) on every TOSCA_r pair, with the same baselines.",
        "benchmarks/bench_pairwise.py",
    ),
    "pairwise_tosca_half": (
        "Full matching, TOSCA_r (every 2nd pair)",
        "Half of the TOSCA_r pairs.",
        "benchmarks/bench_pairwise.py",
    ),
    "pairwise_tosca": (
        "Full matching, TOSCA_r (every 30th pair)",
        "A quick TOSCA_r subset.",
        "benchmarks/bench_pairwise.py",
    ),
    "pairwise_tosca_nrp_only": (
        "Full matching, TOSCA_r (every 60th pair, nrp only)",
        "A quick check of nrp alone.",
        "benchmarks/bench_pairwise.py",
    ),
    "pairwise_catlion": (
        "Full matching, non-isometric lion -> cat",
        "One non-isometric pair, report only.",
        "benchmarks/bench_pairwise.py",
    ),
    "speed_full_seeds": (
        "Full matching: cost of the pose-independent seeds",
        "Each of 20 FAUST_r pairs matched with and without the geodesic seeds in one run: time and error.",
        "benchmarks/speed_full_seeds.py",
    ),
    "pairwise_large": (
        "Full matching, a 50k-vertex pair",
        "A FAUST_r pair subdivided and decimated to 100k faces (differently tessellated): time and "
        "error against the same 5k pair.",
        "benchmarks/pairwise_large.py",
    ),
    "pairwise_scale": (
        "Full matching at 100k and 1M vertices",
        "A FAUST_r pair subdivided and decimated to 100k and 1M vertices per mesh, matched on proxies by "
        "`nrp match`: seconds against one eigsh(k=100) at 100k, peak memory, error at the original "
        "vertices against the 5k pair; TOSCA hi-res cat and dog pairs against TOSCA_r.",
        "benchmarks/pairwise_scale.py",
    ),
    "pairwise_shrec19_fixed_subset2": (
        "Full matching, SHREC'19 (five pairs)",
        "Differently meshed humans with loose pieces: dense error over sampled "
        "vertices and the SMPL-point protocol, with the map quality score.",
        "benchmarks/pairwise_shrec19.py",
    ),
    "pairwise_pfarm": (
        "Partial matching, PFARM (all 25 pairs)",
        "Scan cuts onto the SMPL template (different meshing): mean geodesic error, baselines, time per pair.",
        "benchmarks/bench_pairwise.py",
    ),
    "pairwise_pfarm_check": (
        "Partial matching, PFARM (nrp only, check run)",
        "The same 25 pairs, nrp alone.",
        "benchmarks/bench_pairwise.py",
    ),
    "pairwise_shrec16": (
        "Partial matching, SHREC'16 cut sample",
        "The sample cut on the null shape (train and test).",
        "benchmarks/bench_pairwise.py",
    ),
    "pairwise_smal_all": (
        "Partial-to-partial matching, partial SMAL (all 304 pairs)",
        "Mean geodesic error and overlap IoU of the partial-to-partial mode.",
        "benchmarks/bench_pairwise.py",
    ),
    "pairwise_smal": (
        "Partial-to-partial matching, partial SMAL (every 4th pair)",
        "A subset of the same.",
        "benchmarks/bench_pairwise.py",
    ),
    "parts_centaur": (
        "Multi-part search, centaurs",
        "Tam et al. 2014's Figure 8 experiment: the query's limb found "
        "on every mesh of the scene (true-positive rate per part), K = 2N and --auto.",
        "benchmarks/parts_figure8.py",
    ),
    "parts_horse": ("Multi-part search, horses", "The same on the horses.", "benchmarks/parts_figure8.py"),
    "parts_faust": (
        "Multi-part search, FAUST hands",
        "The same with a whole-hand query on 10 FAUST_r shapes.",
        "benchmarks/parts_figure8.py",
    ),
    "parts_centaur_crop594": (
        "Multi-part search, 594-vertex centaur query",
        "The paper's query size on the 6-centaur scene.",
        "benchmarks/parts_figure8.py",
    ),
    "parts_speed60k": (
        "Multi-part search, speed at the paper's size",
        "594-vertex query, 60k-vertex scene, K = 12, against a 30 s budget.",
        "benchmarks/parts_figure8.py",
    ),
    "parts_hires": (
        "Multi-part search, full-resolution TOSCA cats and dogs",
        "Six posed copies of a class in one scene (152-168k vertices), six queries (four legs, "
        "head, tail) cut with the landmarks, K = 12, at full resolution and with every mesh "
        "decimated to 5k: per copy the best part's TPR (share of the query within 0.05 "
        "sqrt(area)), coverage and leakage of its whole region, seconds against the 5k scene's.",
        "benchmarks/parts_hires.py",
    ),
    "puzzle_faust": (
        "Template-free puzzles, FAUST_r",
        "Pieces of 3-6 poses of one person: error, overlap IoU, cycle "
        "consistency, extra-piece verdicts, against the pairwise partial-to-partial mode.",
        "benchmarks/puzzle_faust.py",
    ),
    "puzzle_faust_subdivide2": (
        "Template-free puzzles, FAUST_r pieces at 16x the vertices",
        "The same puzzles with every piece subdivided twice (11k-50k vertices), solved on proxies "
        "at one spacing and lifted; maps read at the original vertices.",
        "benchmarks/puzzle_faust.py --n 4 --no-baseline --subdivide 2",
    ),
    "puzzle_smal": (
        "Template-free puzzles, partial SMAL",
        "Pairs solved as 2-piece puzzles against the pairwise mode.",
        "benchmarks/puzzle_smal.py",
    ),
    "transfer_faust": (
        "Transfer, 50 FAUST_r pairs",
        "Colour, bump-edit and texture transfer through nrp's maps "
        "against Blender's Data Transfer (oracle, ICP and best alignment).",
        "benchmarks/transfer_faust.py",
    ),
    "transfer_faust_1thread": (
        "Transfer, 50 FAUST_r pairs (one BLAS thread)",
        "The same run with one BLAS thread.",
        "benchmarks/transfer_faust.py",
    ),
    "learned_faust": (
        "Learned correspondence, diffusion net",
        "FAUST_r test shapes onto tr_reg_000: accuracy within "
        "5% of the diameter, with and without ZoomOut refinement, incomplete scans, prediction time.",
        "benchmarks/learned_faust.py",
    ),
    "learned_faust_gcnn": (
        "Learned correspondence, Huang et al.'s GCNN",
        "The same evaluation for the GCNN.",
        "benchmarks/learned_faust.py",
    ),
    "eigen": (
        "Eigenbases",
        "k = 100 eigenpairs: nrp's block shift-invert solver against scipy's eigsh, with "
        "eigenvalue agreement and M-orthonormality.",
        "benchmarks/bench_eigen.py",
    ),
    "shot": (
        "SHOT descriptors",
        "Time per vertex of the numba (threaded and serial) and numpy paths against the "
        "per-vertex reference implementation.",
        "benchmarks/bench_shot.py",
    ),
    "geodesics": (
        "Geodesics",
        "Heat-method distances per source against Dijkstra, and local geodesic discs: time and peak memory.",
        "benchmarks/bench_geodesics.py",
    ),
    "deform_faust_batch": (
        "Deformation report, 100 FAUST_r pose pairs",
        "Stretch (relative edge change) on ground-truth maps with similarity alignment; tolerance verdicts.",
        "benchmarks/deform_faust_batch.py",
    ),
    "batch": (
        "Batch jobs",
        "200 FAUST_r pairs with 1 and 2 workers (speed-up, identical maps) and throughput against one reference.",
        "benchmarks/bench_batch.py",
    ),
    "sample_scenes": (
        "Sample scenes",
        "Near-isometry of the generated poses and generation time.",
        "benchmarks/bench_sample_scenes.py",
    ),
    "extension_match": (
        "Blender extension: matching inside Blender",
        "20 FAUST_r meshes matched by the built zip in a Blender with only its own packages against `nrp match`.",
        "benchmarks/bench_extension_match.py",
    ),
    "addon_modal": (
        "Blender add-on: responsiveness",
        "Progress gaps, main-thread hitches and Esc latency of the add-on's worker-process jobs.",
        "benchmarks/addon_modal.py",
    ),
    "addon_scale": (
        "Blender add-on at 1M vertices",
        "Match, Transfer Colours and Transfer Edit as the modal operators run them, at 5k and 1M "
        "vertices per mesh (FAUST_r pair 0): seconds, longest progress gaps, peak memory of Blender "
        "and of the worker process, errors read at the original 5k vertices.",
        "benchmarks/addon_scale.py",
    ),
    "addon_mesh_io": (
        "Blender add-on: mesh reading and writing",
        "bpy <-> numpy transfer of a 160k-vertex mesh against a plain loop.",
        "benchmarks/bench_addon_mesh_io.py",
    ),
    "extension_build": (
        "Blender extension: building the zips",
        "Build time of the per-platform zips against Blender's own build of the bare add-on.",
        "benchmarks/bench_extension_build.py",
    ),
    "compat_blender42": (
        "Blender 4.2 stack",
        "The core on numpy 1.24 (what Blender 4.2/4.3 ship) against the current stack.",
        "benchmarks/compat_blender42.py",
    ),
    "regression": (
        "Regression reference",
        "The frozen output hashes of the 26 regression cases (compared bit for bit by the harness; no measurements).",
        "benchmarks/regression.py",
    ),
}


def fmt(v) -> str:
    """A scalar as table text: floats to 4 significant digits, paths hidden, pipes escaped."""
    if isinstance(v, bool) or v is None:
        return str(v).lower() if isinstance(v, bool) else "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, int):
        return str(v)
    s = str(v)
    if _PATH.search(s):
        return "(path)"
    s = s.replace("|", "\\|").replace("\n", " ")
    return s if len(s) <= 80 else s[:77] + "..."


def is_scalar(v) -> bool:
    return v is None or isinstance(v, (bool, int, float, str))


def flatten(d: dict, prefix: str = "", depth: int = 3) -> list[tuple[str, object]]:
    """``(dotted key, scalar)`` pairs of ``d`` down to ``depth`` levels; lists of scalars shown when short."""
    out = []
    for k, v in d.items():
        if k in SKIP_KEYS:
            continue
        key = f"{prefix}{k}"
        if is_scalar(v):
            out.append((key, v))
        elif isinstance(v, dict) and depth > 1:
            out.extend(flatten(v, key + ".", depth - 1))
        elif isinstance(v, list) and 0 < len(v) <= 6 and all(is_scalar(x) and not isinstance(x, str) for x in v):
            out.append((key, ", ".join(fmt(x) for x in v)))
    return out


def kv_table(pairs: list[tuple[str, object]]) -> list[str]:
    if not pairs:
        return []
    lines = ["| field | value |", "|---|---|"]
    lines += [f"| `{k}` | {fmt(v)} |" for k, v in pairs[:MAX_ROWS]]
    if len(pairs) > MAX_ROWS:
        lines.append(f"| ... | {len(pairs) - MAX_ROWS} more fields in the JSON |")
    return lines + [""]


def row_table(rows: list[tuple[str, dict]], label: str) -> list[str]:
    """One row per ``(name, dict)``; columns: up to :data:`MAX_COLUMNS` flattened scalar keys.

    When there are more, headline-looking keys (:data:`HEADLINE`) are shown first, each group in
    the JSON's order.
    """
    flat = [(name, dict(flatten(r, depth=3))) for name, r in rows]
    columns: list[str] = []
    for _, f in flat:
        columns += [k for k in f if k not in columns]
    if not columns:
        return []
    if len(columns) > MAX_COLUMNS:
        columns = [c for c in columns if HEADLINE.search(c)] + [c for c in columns if not HEADLINE.search(c)]
    shown = columns[:MAX_COLUMNS]
    lines = ["| " + " | ".join([label, *(f"`{c}`" for c in shown)]) + " |", "|" + "---|" * (len(shown) + 1)]
    for name, f in flat:
        lines.append("| " + " | ".join([fmt(name), *(fmt(f[c]) if c in f else "" for c in shown)]) + " |")
    if len(columns) > MAX_COLUMNS:
        lines += ["", f"({len(columns) - MAX_COLUMNS} more columns in the JSON.)"]
    return lines + [""]


def meta_lines(d: dict) -> list[str]:
    """The machine, versions and command the file recorded (from the top level or a ``benchmark`` block)."""
    src = d["benchmark"] if isinstance(d.get("benchmark"), dict) else d
    out = []
    for key in ("machine", "versions"):
        block = src.get(key) or d.get(key)
        if isinstance(block, dict):
            items = [
                f"{k} {fmt(v)}"
                for k, v in flatten(block, depth=2)
                if not k.startswith(("load", "sys_path")) and fmt(v) not in ("(path)", "")
            ]
            out.append(f"- {key}: " + "; ".join(items))
    command = src.get("command") or d.get("command")
    if isinstance(command, str):
        out.append(f"- command: `{fmt(command)}`")
    for key in ("date_utc", "started_utc"):
        if isinstance(d.get(key), str):
            out.append(f"- date: {d[key]}")
    return out + [""] if out else []


def body(stem: str, d: dict) -> list[str]:
    """The tables of one result file."""
    if stem == "regression":
        cases = d.get("cases", {})
        return [f"{len(cases)} cases; run `.venv/bin/python benchmarks/regression.py` to compare.", ""]
    out: list[str] = []
    rest = {k: v for k, v in d.items() if k not in META_KEYS}
    if isinstance(rest.get("summary"), dict):
        out += ["Summary:", ""] + kv_table(flatten(rest.pop("summary"), depth=2))
    scalars = [(k, v) for k, v in rest.items() if is_scalar(v) and k not in SKIP_KEYS]
    out += kv_table(scalars)
    for k, v in rest.items():
        if k in SKIP_KEYS or is_scalar(v):
            continue
        if isinstance(v, dict) and sum(isinstance(x, dict) for x in v.values()) >= 2:
            out += [f"`{k}`:", ""] + row_table([(n, x) for n, x in v.items() if isinstance(x, dict)], k)
            out += kv_table([(n, x) for n, x in v.items() if is_scalar(x) and n not in SKIP_KEYS])
        elif isinstance(v, dict):
            out += [f"`{k}`:", ""] + kv_table(flatten(v, depth=2))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            if len(v) <= MAX_LIST_ROWS:
                names = [
                    str(x.get("pair") or x.get("label") or x.get("name") or x.get("n_vertices") or i)
                    for i, x in enumerate(v)
                ]
                out += [f"`{k}`:", ""] + row_table(list(zip(names, v)), k)
            else:
                out += [f"`{k}`: {len(v)} rows in the JSON.", ""]
    return out


def render(results: Path = RESULTS) -> str:
    files = {p.stem: p for p in sorted(results.glob("*.json"))}
    order = [s for s in SECTIONS if s in files] + sorted(s for s in files if s not in SECTIONS)
    lines = [
        "# Benchmark results",
        "",
        "<!-- Generated by benchmarks/make_benchmarks_md.py from benchmarks/results/*.json; do not edit. -->",
        "",
        "Errors are mean geodesic error x 100 per sqrt(target area) unless a field says otherwise; times are "
        "wall seconds on the machine each section names. Each section names the script that wrote the file; "
        "the JSON holds every per-pair row.",
        "",
        "## Contents",
        "",
    ]
    titles = {s: SECTIONS.get(s, (s, "", ""))[0] for s in order}
    lines += [f"- [{titles[s]}](#{s.replace('_', '-')}) (`{s}.json`)" for s in order] + [""]
    for stem in order:
        d = json.loads(files[stem].read_text())
        title, what, script = SECTIONS.get(stem, (stem, "", ""))
        lines += [
            f'<a id="{stem.replace("_", "-")}"></a>',
            "",
            f"## {title}",
            "",
            f"`benchmarks/results/{stem}.json`" + (f", written by `{script}`." if script else "."),
            "",
        ]
        if what:
            lines += [what, ""]
        if isinstance(d, dict):
            lines += meta_lines(d) + body(stem, d)
    return "\n".join(lines).rstrip() + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only compare with docs/benchmarks.md")
    args = ap.parse_args(argv)
    text = render()
    if args.check:
        same = OUTPUT.exists() and OUTPUT.read_text() == text
        print("docs/benchmarks.md is up to date" if same else "docs/benchmarks.md differs from the results")
        return 0 if same else 1
    OUTPUT.write_text(text)
    print(f"wrote {OUTPUT.relative_to(ROOT)} ({len(text.splitlines())} lines)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

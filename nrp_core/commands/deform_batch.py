"""``nrp deform-batch MANIFEST -o REPORT.json``: deformation reports for many matched pairs.

MANIFEST is a CSV with a header naming at least ``map,source,target`` (optional
``id``, ``critical``). Every row gets the summary of :func:`nrp_core.deform.deformation_report`
and, with ``--tolerance``, a verdict; the report lists the pairs out of tolerance and
the rows that failed (a bad row is an error entry, the batch goes on).
Exit codes: 0 all checked pairs within tolerance, 3 some pair out of tolerance or in
error, 2 bad manifest.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

from nrp_core.cli_checks import check_output_path, finite_float, json_safe
from nrp_core.errors import NRPInputError
from nrp_core.fileio import atomic_write_text
from nrp_core.input_files import read_input_text

NAME = "deform-batch"
HELP = "deformation reports for every row of a manifest; list the pairs out of tolerance"


def add_arguments(parser) -> None:
    parser.add_argument("manifest", metavar="MANIFEST", help="CSV with columns map,source,target[,id,critical]")
    parser.add_argument("--align", choices=["none", "rigid", "similarity"], default="rigid")
    parser.add_argument(
        "--tolerance",
        type=finite_float(0.0, example=0.01),
        default=None,
        help="allowed displacement, model units (>= 0)",
    )
    parser.add_argument("-o", "--output", metavar="REPORT.json", required=True)


def read_manifest(path: str) -> list[dict[str, str]]:
    p = Path(path)
    text = read_input_text(p, "manifest")
    if "\x00" in text:
        raise NRPInputError(
            f"cannot read manifest '{p}': it holds a NUL byte (binary data, not CSV text). "
            "Fix: pass a CSV text file with a header line map,source,target."
        )
    try:
        rows = list(csv.DictReader(io.StringIO(text, newline="")))
    except (csv.Error, UnicodeDecodeError) as exc:
        raise NRPInputError(
            f"cannot read manifest '{p}': {exc}. Fix: a CSV with a header line map,source,target."
        ) from None
    if not rows or not {"map", "source", "target"} <= set(rows[0]):
        raise NRPInputError(f"manifest '{p}' needs a header with the columns map, source and target. Fix: add it.")
    base = p.parent
    for i, r in enumerate(rows):
        r.setdefault("id", "")
        r["id"] = r["id"] or str(i)
        for key in ("map", "source", "target", "critical"):
            if r.get(key) and not Path(r[key]).is_absolute():
                r[key] = str(base / r[key])
    return rows


def run(args, ctx) -> dict:
    from nrp_core.commands.deform import _read_int_list
    from nrp_core.deform import deformation_report
    from nrp_core.maps import Map
    from nrp_core.mesh import load_shape

    check_output_path(args.output, (".json",), example="report.json")
    rows = read_manifest(args.manifest)
    entries, out_of_tol, errors = [], [], []
    for i, r in enumerate(rows):
        ctx.progress(f"pair {i + 1}/{len(rows)}: {r['id']}")
        try:
            crit = _read_int_list(r["critical"], "critical vertex list") if r.get("critical") else None
            rep = deformation_report(
                load_shape(r["source"]),
                load_shape(r["target"]),
                Map.load(r["map"]),
                align=args.align,
                tolerance=args.tolerance,
                critical=crit,
            )
        except NRPInputError as exc:
            errors.append({"id": r["id"], "error": str(exc)})
            entries.append({"id": r["id"], "status": "error", "error": str(exc)})
            continue
        e = {
            "id": r["id"],
            "status": "ok",
            "map": r["map"],
            "magnitude": rep.summary["magnitude"],
            "edge_change": rep.summary["edge_change"],
            "matched_fraction": rep.summary["matched_fraction"],
            "tolerance": rep.tolerance,
        }
        if not rep.within_tolerance:
            e["status"] = "out_of_tolerance"
            out_of_tol.append(
                {"id": r["id"], "n_failed": rep.tolerance["n_failed"], "worst": rep.tolerance["worst"][:3]}
            )
        entries.append(e)
    report = {
        "manifest": args.manifest,
        "align": args.align,
        "tolerance": args.tolerance,
        "n_pairs": len(rows),
        "n_out_of_tolerance": len(out_of_tol),
        "n_errors": len(errors),
        "out_of_tolerance": out_of_tol,
        "errors": errors,
        "pairs": entries,
    }
    report, not_finite = json_safe(report)
    warnings = (
        [f"not a finite number, written as null in the report: {', '.join(not_finite[:5])}"] if not_finite else []
    )
    report["warnings"] = warnings
    atomic_write_text(args.output, json.dumps(report, indent=2, default=float, allow_nan=False))
    if not ctx.json_output:
        print(f"{len(rows)} pairs: {len(out_of_tol)} out of tolerance, {len(errors)} errors; report {args.output}")
        for o in out_of_tol:
            print(f"  out of tolerance: {o['id']} ({o['n_failed']} vertices)")
        for e in errors:
            print(f"  error: {e['id']}: {e['error']}")
    code = 3 if (out_of_tol or errors) else 0
    return {
        "exit_code": code,
        "report": args.output,
        "n_pairs": len(rows),
        "n_out_of_tolerance": len(out_of_tol),
        "n_errors": len(errors),
        "warnings": warnings,
    }

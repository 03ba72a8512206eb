"""``nrp deform MAP SOURCE TARGET``: per-vertex displacement and stretch, tolerance verdict.

Exit codes: 0 ran and everything checked is within tolerance (or no tolerance given),
3 ran and something is out of tolerance, 2 bad input, 1 internal failure.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from nrp_core.cli_checks import MESH_OUTPUT_SUFFIXES, check_output_path, finite_float, json_safe
from nrp_core.errors import NRPInputError
from nrp_core.fileio import atomic_path, atomic_write_text
from nrp_core.input_files import check_input_file, read_input_text
from nrp_core.maps import Map
from nrp_core.mesh import load_shape
from nrp_core.palette import heat_colors, linear_to_srgb8

NAME = "deform"
HELP = "measure how each point moved between matched shapes; check a tolerance"


def add_arguments(parser) -> None:
    parser.add_argument("map", metavar="MAP", help="map file SOURCE -> TARGET (from 'nrp match SOURCE TARGET')")
    parser.add_argument("source", metavar="SOURCE", help="source mesh (the reference / design)")
    parser.add_argument("target", metavar="TARGET", help="target mesh (the scan / later stage)")
    parser.add_argument(
        "--align",
        choices=["none", "rigid", "similarity"],
        default="rigid",
        help="best alignment of the matched points before measuring (default rigid)",
    )
    parser.add_argument(
        "--tolerance",
        type=finite_float(0.0, example=0.01),
        default=None,
        help="allowed displacement, model units (>= 0)",
    )
    parser.add_argument(
        "--critical",
        metavar="FILE",
        default=None,
        help="source vertex ids that must stay within tolerance (.npy or text, one per line)",
    )
    parser.add_argument(
        "--regions",
        metavar="FILE",
        default=None,
        help="per-source-vertex integer labels (.npy or text; -1 none) summarised separately",
    )
    parser.add_argument(
        "--stretch-radius",
        type=finite_float(0.0, 1.0, lo_open=True, example=0.08),
        default=0.08,
        help="stretch neighbourhood / sqrt(area), in (0, 1] (default 0.08)",
    )
    parser.add_argument(
        "--ply",
        metavar="OUT.ply",
        default=None,
        help=f"also write the source coloured by displacement ({', '.join(MESH_OUTPUT_SUFFIXES)})",
    )
    parser.add_argument("--histogram", metavar="OUT.png", default=None, help="also write a histogram of displacements")
    parser.add_argument("-o", "--output", metavar="REPORT.json", required=True, help="report file")


def _read_int_list(path: str, what: str) -> np.ndarray:
    p = check_input_file(path, "field")
    try:
        if p.suffix == ".npy":
            arr = np.load(p, allow_pickle=False)
        else:
            arr = np.array([float(x) for x in read_input_text(p, "field").replace(",", " ").split()])
    except NRPInputError:
        raise
    except Exception as exc:
        raise NRPInputError(
            f"cannot read {what} '{p}': {type(exc).__name__}: {exc}. Fix: one integer per line, or a .npy array."
        ) from None
    arr = np.asarray(arr).reshape(-1)
    if arr.size and (not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr))):
        raise NRPInputError(f"{what} '{p}' holds non-integer values. Fix: list vertex indices.")
    return arr.astype(np.int64)


#: Per-vertex arrays written beside the report as ``<report stem>_<key>.npy``.
ARRAYS = ("displacement", "magnitude", "normal_displacement", "stretch", "area_change", "edge_change")


def check_outputs(args) -> None:
    """Check every path ``nrp deform`` will write before any work starts (report, side arrays,
    ``--ply``, ``--histogram``)."""
    out = check_output_path(args.output, (".json",), example="report.json")
    for key in ARRAYS:
        check_output_path(f"{out.with_suffix('')}_{key}.npy", (".npy",), option="-o's side file")
    if args.ply:
        check_output_path(args.ply, MESH_OUTPUT_SUFFIXES, option="--ply", example="moved.ply")
    if args.histogram:
        check_output_path(args.histogram, (".png",), option="--histogram", example="hist.png")


def _write_histogram(path: str, magnitude: np.ndarray, tolerance: float | None) -> None:
    """A PNG histogram of the finite displacement magnitudes ``(n,) float64``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=120)
    ax.hist(magnitude[np.isfinite(magnitude)], bins=50, color="#4a7bd0")
    if tolerance is not None:
        ax.axvline(tolerance, color="#d03030", label=f"tolerance {tolerance:g}")
        ax.legend()
    ax.set_xlabel("displacement (model units)")
    ax.set_ylabel("vertices")
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)


def _write_files(args, rep, out: Path) -> dict[str, str]:
    """Write the side arrays, ``--ply`` and ``--histogram``; return ``{key: path}``. On a
    failure the files this call already wrote are removed (no half set is left behind)."""
    written: dict[str, str] = {}
    try:
        for key in ARRAYS:
            path = Path(f"{out.with_suffix('')}_{key}.npy")
            with atomic_path(path, suffix=".npy") as tmp:
                np.save(tmp, getattr(rep, key), allow_pickle=False)
            written[key] = str(path)
        if args.ply:
            from nrp_core.mesh import read_mesh_arrays, save_mesh

            v, f = read_mesh_arrays(args.source)
            save_mesh(args.ply, v, f, vertex_colors=linear_to_srgb8(heat_colors(rep.magnitude, args.tolerance)))
            written["ply"] = args.ply
        if args.histogram:
            _write_histogram(args.histogram, rep.magnitude, args.tolerance)
            written["histogram"] = args.histogram
    except BaseException:
        for path in written.values():
            Path(path).unlink(missing_ok=True)
        raise
    return written


def run(args, ctx) -> dict:
    from nrp_core.deform import deformation_report

    check_outputs(args)
    vmap = Map.load(args.map)
    source = load_shape(args.source)
    target = load_shape(args.target)
    critical = _read_int_list(args.critical, "critical vertex list") if args.critical else None
    regions = _read_int_list(args.regions, "region labels") if args.regions else None
    ctx.progress("measuring displacements")
    rep = deformation_report(
        source,
        target,
        vmap,
        align=args.align,
        tolerance=args.tolerance,
        critical=critical,
        regions=regions,
        stretch_radius=args.stretch_radius,
    )
    out = Path(args.output)
    written = _write_files(args, rep, out)
    report, not_finite = json_safe({**rep.to_json(), "files": written})
    warnings = (
        [
            f"not a finite number, written as null in the report: {', '.join(not_finite[:5])}"
            + (f" and {len(not_finite) - 5} more" if len(not_finite) > 5 else "")
        ]
        if not_finite
        else []
    )
    report["warnings"] = warnings
    try:
        atomic_write_text(out, json.dumps(report, indent=2, default=float, allow_nan=False))
    except BaseException:
        for path in written.values():
            Path(path).unlink(missing_ok=True)
        raise
    s = rep.summary["magnitude"]
    if not ctx.json_output:
        print(
            f"displacement: mean {s.get('mean', float('nan')):.4g}, max {s.get('max', float('nan')):.4g} "
            f"({rep.summary['matched_fraction']:.0%} of vertices matched); median edge change "
            f"{rep.summary['edge_change'].get('median', float('nan')):.2%}"
        )
        if rep.tolerance is not None:
            t = rep.tolerance
            print(
                f"tolerance {t['tolerance']:g} on {t['checked']}: {'PASS' if t['passed'] else 'FAIL'} "
                f"({t['n_failed']} of {t['n_checked']} out)"
            )
    code = 0 if rep.within_tolerance else 3
    return {
        "exit_code": code,
        "report": str(out),
        "within_tolerance": rep.within_tolerance,
        "summary": {"magnitude": s, "matched_fraction": rep.summary["matched_fraction"]},
        "warnings": warnings,
    }

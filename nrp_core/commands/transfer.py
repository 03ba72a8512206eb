"""``nrp transfer MAP SOURCE TARGET --field FIELD.npy -o OUT.npy [--offsets]``."""

from __future__ import annotations

import numpy as np

from nrp_core.cli_checks import check_output_path
from nrp_core.errors import NRPInputError
from nrp_core.fileio import atomic_path
from nrp_core.input_files import check_input_file
from nrp_core.maps import Map
from nrp_core.mesh import load_shape

NAME = "transfer"
HELP = "carry a per-vertex field (colours, values, edits) from SOURCE to TARGET through a map"


def add_arguments(parser) -> None:
    parser.add_argument("map", metavar="MAP", help="map TARGET -> SOURCE (as 'nrp match TARGET SOURCE' writes it)")
    parser.add_argument("source", metavar="SOURCE", help="mesh the field lives on")
    parser.add_argument("target", metavar="TARGET", help="mesh to carry it to")
    parser.add_argument("--field", metavar="FIELD.npy", required=True, help="(n_source, d) per-vertex values")
    parser.add_argument(
        "--offsets",
        action="store_true",
        help="the field is (n, 3) displacements (an edit): re-orient them in the target's local frames",
    )
    parser.add_argument("--scale", action="store_true", help="with --offsets: scale edits by the local size ratio")
    parser.add_argument(
        "--precision",
        choices=["surface", "vertex", "soft"],
        default="surface",
        help="surface points (default), nearest matched vertex, or top-k blend",
    )
    parser.add_argument(
        "-o", "--output", metavar="OUT.npy", required=True, help="(n_target, d) float64, NaN where no counterpart"
    )


def read_field(path: str) -> tuple[np.ndarray, list[str]]:
    """The ``--field`` array ``(n_source, ...)`` of real numbers, and warnings about it.

    Refused (:class:`NRPInputError`): a missing or unreadable file, a non-numeric or
    0-d array, +-inf anywhere. NaN is allowed (a "no value" marker, as transfer writes it)
    but gives a warning: those vertices carry NaN onwards.
    """
    p = check_input_file(path, "field")
    try:
        field = np.load(p, allow_pickle=False)
    except Exception as exc:
        raise NRPInputError(
            f"cannot read field '{p}': {type(exc).__name__}: {exc}. Fix: save it with numpy.save (no pickled objects)."
        ) from None
    if (
        not isinstance(field, np.ndarray)
        or field.ndim == 0
        or not (
            np.issubdtype(field.dtype, np.integer) or np.issubdtype(field.dtype, np.floating) or field.dtype == bool
        )
    ):
        kind = f"{field.dtype} {field.shape}" if isinstance(field, np.ndarray) else type(field).__name__
        raise NRPInputError(
            f"field '{p}' must be an (n_source, ...) array of numbers, found {kind}. "
            "Fix: save per-vertex values with numpy.save."
        )
    if len(field) == 0:
        raise NRPInputError(
            f"field '{p}' holds no values (shape {field.shape}). Fix: save one row per source vertex with numpy.save."
        )
    if np.issubdtype(field.dtype, np.floating):
        inf = np.isinf(field)
        if inf.any():
            raise NRPInputError(
                f"field '{p}' holds {int(inf.sum())} infinite value(s). "
                "Fix: replace them by finite values (or NaN for 'no value') before transferring."
            )
        nan = np.isnan(field).reshape(len(field), -1).any(axis=1)
        if nan.any():
            return field, [
                f"field '{p}' has NaN on {int(nan.sum())} of {len(field)} source vertices; "
                "target vertices matched there get NaN."
            ]
    return field, []


def run(args, ctx) -> dict:
    from nrp_core.transfer import transfer_field

    check_output_path(args.output, (".npy",), example="out.npy")
    field, warnings = read_field(args.field)
    vmap = Map.load(args.map)
    if not (vmap.target >= 0).any():
        raise NRPInputError(
            f"the map '{args.map}' matches no vertex (every entry is -1), so nothing can be carried. "
            "Fix: pass a map TARGET -> SOURCE that matches some vertices ('nrp match TARGET SOURCE')."
        )
    source = load_shape(args.source)
    target = load_shape(args.target)
    ctx.progress("transferring")
    out = transfer_field(
        vmap, source, target, field, precision=args.precision, offsets=args.offsets, scale_by_size=args.scale
    )
    with atomic_path(args.output, suffix=".npy") as tmp:
        with open(tmp, "wb") as fh:  # a file object: np.save adds no second '.npy'
            np.save(fh, out, allow_pickle=False)
    covered = float(np.isfinite(out.reshape(len(out), -1)).all(axis=1).mean()) if len(out) else 0.0
    if covered == 0.0:
        warnings.append(
            "no target vertex received a value (the output is all NaN). "
            "Fix: check the map is TARGET -> SOURCE for these meshes and matches some vertices."
        )
    if not ctx.json_output:
        print(f"wrote {args.output}: {out.shape} values, {covered:.1%} of target vertices covered")
    return {"output": args.output, "shape": list(out.shape), "covered_fraction": covered, "warnings": warnings}

"""``nrp transfer MAP SOURCE TARGET --field FIELD.npy -o OUT.npy [--offsets]``."""

from __future__ import annotations

import numpy as np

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
    parser.add_argument("--offsets", action="store_true", help="the field is (n, 3) displacements (an edit): re-orient them in the target's local frames")
    parser.add_argument("--scale", action="store_true", help="with --offsets: scale edits by the local size ratio")
    parser.add_argument("--precision", choices=["surface", "vertex", "soft"], default="surface",
                        help="surface points (default), nearest matched vertex, or top-k blend")
    parser.add_argument("-o", "--output", metavar="OUT.npy", required=True, help="(n_target, d) float64, NaN where no counterpart")


def run(args, ctx) -> dict:
    from nrp_core.transfer import transfer_field

    p = check_input_file(args.field, "field")
    try:
        field = np.load(p, allow_pickle=False)
    except Exception as exc:
        raise NRPInputError(f"cannot read field '{p}': {type(exc).__name__}: {exc}. Fix: save it with numpy.save (no pickled objects).") from None
    vmap = Map.load(args.map)
    source = load_shape(args.source)
    target = load_shape(args.target)
    ctx.progress("transferring")
    out = transfer_field(vmap, source, target, field, precision=args.precision, offsets=args.offsets, scale_by_size=args.scale)
    with atomic_path(args.output) as tmp:
        np.save(tmp, out, allow_pickle=False)
    covered = float(np.isfinite(out.reshape(len(out), -1)).all(axis=1).mean())
    if not ctx.json_output:
        print(f"wrote {args.output}: {out.shape} values, {covered:.1%} of target vertices covered")
    return {"output": args.output, "shape": list(out.shape), "covered_fraction": covered}

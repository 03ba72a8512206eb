"""``nrp train (--faust DATA_DIR | --manifest CSV --reference MESH) -o MODEL.npz``: learn a map to a reference."""

from __future__ import annotations

from pathlib import Path

from nrp_core.cli_checks import check_output_path, finite_float, int_range, positive_int
from nrp_core.errors import NRPInputError

NAME = "train"
HELP = "train a learned correspondence model onto a reference shape (needs torch: pip install 'nrp[train]')"


def add_arguments(parser) -> None:
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument(
        "--faust",
        metavar="DATA_DIR",
        help="the shared data folder: train on FAUST_r tr_reg_000-079, reference tr_reg_000",
    )
    src.add_argument(
        "--manifest",
        metavar="CSV",
        help="rows 'mesh,labels.npy': labels = int reference vertex per mesh vertex, -1 none",
    )
    parser.add_argument("--reference", metavar="MESH", help="the reference mesh (with --manifest)")
    parser.add_argument(
        "-o", "--output", required=True, metavar="MODEL.npz", help="model file to write (npz, no pickle)"
    )
    parser.add_argument(
        "--arch",
        default="diffusion",
        choices=["diffusion", "gcnn"],
        help="diffusion (default): spectral diffusion net; gcnn: the geodesic CNN of Huang et al.",
    )
    parser.add_argument(
        "--inputs",
        choices=["shot+wks", "shot"],
        default=None,
        help="per-vertex input: shot+wks (default for diffusion) or shot (default for gcnn, as Huang et al.)",
    )
    parser.add_argument(
        "--epochs", type=positive_int(1, 100000, example=30), default=30, help="passes over the shapes (default 30)"
    )
    parser.add_argument(
        "--time-limit",
        type=finite_float(0.0, lo_open=True, example=600),
        default=None,
        metavar="S",
        help="stop training at the first step after S seconds of training (mid-epoch; the model is saved)",
    )
    parser.add_argument("--threads", type=positive_int(1, 1024, example=1), default=1, help="torch threads (default 1)")
    parser.add_argument(
        "--lr",
        type=finite_float(0.0, 1.0, lo_open=True, example=1e-3),
        default=1e-3,
        help="Adam learning rate (default 1e-3)",
    )
    parser.add_argument(
        "--lr-schedule",
        default="constant",
        choices=["constant", "cosine"],
        help="constant (default) or cosine decay to lr/50 over the epochs",
    )
    parser.add_argument(
        "--rows",
        type=positive_int(1, example=1500),
        default=1500,
        help="labelled vertices per shape and step (default 1500)",
    )
    parser.add_argument("--seed", type=int_range(0, example=0), default=0)
    parser.add_argument(
        "--init",
        metavar="MODEL.npz",
        default=None,
        help="fine-tune this trained model (its architecture and features are kept; --arch is ignored)",
    )
    parser.add_argument(
        "--incomplete-copies",
        type=int_range(0, 100, example=1),
        default=0,
        metavar="N",
        help="add N incomplete versions (cuts/holes removing 10-45%%) of every training shape (default 0)",
    )


def _manifest(path: str):
    import numpy as np

    from nrp_core.input_files import check_input_file, read_input_text
    from nrp_core.learn.data import LabelledShape

    items = []
    for k, line in enumerate(read_input_text(path, "manifest").splitlines()):
        parts = [p.strip() for p in line.split(",")]
        if not line.strip() or parts[0].lower() == "mesh":
            continue
        if len(parts) < 2:
            raise NRPInputError(f"{path}:{k + 1}: expected 'mesh,labels.npy'. Fix: one training shape per row.")
        check_input_file(parts[1], "field")
        try:
            lab = np.load(parts[1], allow_pickle=False)
        except Exception as exc:
            raise NRPInputError(
                f"{path}:{k + 1}: cannot read labels '{parts[1]}' ({exc}). Fix: an int .npy per mesh."
            ) from None
        items.append(LabelledShape(Path(parts[0]).stem, Path(parts[0]), np.asarray(lab, dtype=np.int64).ravel()))
    if not items:
        raise NRPInputError(f"'{path}' lists no training shapes. Fix: rows 'mesh,labels.npy'.")
    return items


def run(args, ctx) -> dict:
    from nrp_core.learn.data import FAUST_REFERENCE, faust_labelled, faust_root
    from nrp_core.learn.training import train_model
    from nrp_core.mesh import load_shape

    check_output_path(args.output, (".npz",), example="model.npz")
    if args.faust:
        items = faust_labelled(args.faust)
        ref_path, ref_name = faust_root(args.faust) / "off" / f"{FAUST_REFERENCE}.off", FAUST_REFERENCE
    else:
        if not args.reference:
            raise NRPInputError("--manifest needs --reference MESH. Fix: pass the reference mesh the labels refer to.")
        items, ref_path, ref_name = _manifest(args.manifest), Path(args.reference), Path(args.reference).stem
    ref = load_shape(ref_path)
    for it in items:
        if it.labels.max(initial=-1) >= ref.n_original:
            raise NRPInputError(
                f"labels of '{it.name}' point past the reference's {ref.n_original} vertices. Fix: label with reference vertex ids."
            )
    if args.incomplete_copies < 0:
        raise NRPInputError(f"--incomplete-copies must be >= 0, got {args.incomplete_copies}. Fix: e.g. 1.")
    init = None
    if args.init:
        from nrp_core.learn.model import LearnedModel

        init = LearnedModel.load(args.init)
    from nrp_core.learn.features import FeatureSpec

    inputs = args.inputs or ("shot" if args.arch == "gcnn" else "shot+wks")
    spec = FeatureSpec(n_wks=0) if inputs == "shot" else FeatureSpec()
    model, rec = train_model(
        items,
        ref.n_original,
        ref_name,
        arch=args.arch,
        spec=spec,
        epochs=args.epochs,
        lr=args.lr,
        n_rows=args.rows,
        seed=args.seed,
        threads=args.threads,
        time_limit_s=args.time_limit,
        log=ctx.progress,
        incomplete_copies=args.incomplete_copies,
        init=init,
        lr_schedule=args.lr_schedule,
    )
    model.save(args.output)
    if not ctx.json_output:
        print(
            f"{args.output}: {model.config.get('arch')}, {len(items)} shapes, {rec['epochs']} epochs, final loss {rec['loss'][-1]:.3f}, "
            f"{rec['train_time_s']:.0f} s training ({rec['threads']} threads)"
        )
    return {
        "output": str(args.output),
        "arch": model.config.get("arch"),
        "epochs": rec["epochs"],
        "loss": rec["loss"][-1],
        "train_time_s": rec["train_time_s"],
        "threads": rec["threads"],
    }

"""``nrp batch``: match many pairs, on local worker processes or a Dask cluster, resumably.

    nrp batch MANIFEST -o DIR [--workers N | --scheduler tcp://HOST:8786]
    nrp batch --reference REF.ply --folder SCANS/ -o DIR

Each job is exactly ``nrp match SOURCE TARGET`` (same loader, same matcher, same options);
results go to ``DIR/maps/<job>.npz`` and ``DIR/summary.csv``. Running the same command again
skips finished jobs and redoes only missing or failed ones. Exit code 0 when every job
finished, 3 when the batch ran but some jobs are error rows, 2 for unusable arguments.
SIGTERM (e.g. ``kill``, a cluster's job limit) stops the batch as Ctrl-C does: the jobs in
flight are dropped, ``summary.csv`` is written with what finished, exit code 1.
"""

from __future__ import annotations

import contextlib
import json
import signal
import sys
import threading
from typing import Iterator

from nrp_core.batch.manifest import MODES
from nrp_core.cli_checks import check_output_path, positive_int
from nrp_core.errors import NRPInputError

NAME = "batch"
HELP = "match many pairs (manifest or folder vs reference) on local workers or a Dask cluster; resumable"
INTERRUPTED = (
    "interrupted; the jobs that finished are kept in the output folder and the ones in flight were "
    "dropped. Fix: run the same command again to resume (finished jobs are skipped)"
)


class Terminated(KeyboardInterrupt):
    """SIGTERM arrived: the batch stops as on Ctrl-C (the CLI reports :data:`INTERRUPTED`)."""


@contextlib.contextmanager
def sigterm_stops() -> Iterator[None]:
    """While active (main thread only), SIGTERM raises :class:`Terminated`; the old handler comes back after."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "SIGTERM"):
        yield
        return

    def handler(signum, frame):
        raise Terminated()

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def add_arguments(parser) -> None:
    parser.add_argument(
        "manifest",
        nargs="?",
        metavar="MANIFEST",
        help="CSV (source,target[,mode,id,options]) or JSON-lines file of jobs; paths relative to it",
    )
    parser.add_argument("-o", "--output", required=True, metavar="DIR", help="output folder (maps/, summary.csv)")
    parser.add_argument("--reference", metavar="REF", help="match every scan in --folder against this mesh")
    parser.add_argument("--folder", metavar="SCANS", help="folder of scans (with --reference)")
    parser.add_argument("--pattern", default="*", help="file-name pattern inside --folder (default: all mesh files)")
    parser.add_argument(
        "--mode",
        default="auto",
        choices=list(MODES),
        help="matching mode for jobs that do not name one (default auto; a target ending in .npz is "
        "a trained model from 'nrp train': the job is a learned prediction)",
    )
    parser.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="matcher option for every job (value parsed as JSON), e.g. --option k_final=80",
    )
    parser.add_argument(
        "--workers",
        type=positive_int(1, 1024, example=2),
        default=None,
        help="local worker processes, 1-1024 (default: CPU cores)",
    )
    parser.add_argument(
        "--threads-per-worker",
        type=positive_int(1, 1024, example=1),
        default=None,
        help="BLAS threads per local worker (default: cores / workers)",
    )
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="run on an existing Dask cluster, e.g. tcp://host:8786 (needs nrp[cluster])",
    )
    parser.add_argument(
        "--cache-dir",
        default=None,
        help="per-shape cache shared by all workers (default: $NRP_CACHE_DIR or the user cache)",
    )
    parser.add_argument(
        "--max-attempts",
        type=positive_int(1, 100, example=3),
        default=3,
        help="runs of a job whose worker died, 1-100 (default 3)",
    )


def _options(pairs: list[str]) -> dict:
    out = {}
    for item in pairs:
        key, sep, val = item.partition("=")
        if not sep or not key.strip():
            raise NRPInputError(f"--option '{item}' is not KEY=VALUE. Fix: write e.g. --option k_final=80.")
        try:
            out[key.strip()] = json.loads(val)
        except json.JSONDecodeError:
            out[key.strip()] = val
    return out


def run(args, ctx) -> dict:
    from nrp_core.batch import folder_jobs, format_report, read_manifest, run_batch

    check_output_path(args.output, folder=True, example="batch_out")
    opts = _options(args.option)
    if args.manifest and (args.reference or args.folder):
        raise NRPInputError("give either a MANIFEST or --reference with --folder, not both. Fix: drop one of them.")
    if args.manifest:
        jobs = read_manifest(args.manifest, mode=args.mode, options=opts)
    elif args.reference and args.folder:
        jobs = folder_jobs(args.reference, args.folder, mode=args.mode, options=opts, pattern=args.pattern)
    else:
        raise NRPInputError("nothing to match. Fix: pass a MANIFEST file, or --reference REF --folder SCANS/.")
    if args.scheduler and args.workers:
        raise NRPInputError("--workers is for local runs; a Dask cluster has its own workers. Fix: drop --workers.")
    with sigterm_stops():
        rep = run_batch(
            jobs,
            args.output,
            workers=args.workers,
            scheduler=args.scheduler,
            cache_dir=args.cache_dir,
            threads_per_worker=args.threads_per_worker,
            max_attempts=args.max_attempts,
            progress=not ctx.quiet,
            stream=sys.stderr,
        )
    if not ctx.quiet:
        print(format_report(rep), file=sys.stderr, flush=True)
    if rep["errors"] or rep["not_run"]:
        rep["exit_code"] = 3
    return rep

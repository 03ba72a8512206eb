"""The ``nrp`` command.

Each sub-command lives in its own module under :mod:`nrp_core.commands` and exposes
``NAME``, ``HELP``, ``add_arguments(parser)`` and ``run(args, ctx) -> dict``; this
file only dispatches. Exit codes: 0 success, 2 bad input or usage (one ``error: ...``
line on stderr naming the problem and the fix), 1 internal failure; a command may
return ``{"exit_code": 3, ...}`` for "ran, but out of tolerance", and ``{"warnings": [...]}``
for results that are empty or partly not finite (and every mesh repair,
:class:`~nrp_core.errors.MeshRepairWarning`, comes first): each is printed as one ``warning: ...``
line on stderr and kept in the ``--json`` line (always present there, ``[]`` when none).
Non-finite numbers in a result become ``null`` with a warning naming them, so the JSON
line never holds a bare ``NaN``.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
import traceback
import warnings
from dataclasses import dataclass, field
from typing import Any, Sequence

from nrp_core import __version__
from nrp_core.cli_checks import flag_non_finite
from nrp_core.errors import MeshRepairWarning, NRPCancelled, NRPInputError

#: Sub-command modules, in the order ``nrp --help`` lists them.
COMMAND_MODULES = [
    "nrp_core.commands.info",
    "nrp_core.commands.extension",
    "nrp_core.commands.make_samples",
    "nrp_core.commands.deform",
    "nrp_core.commands.deform_batch",
    "nrp_core.commands.transfer",
    "nrp_core.commands.demo",
    "nrp_core.commands.parts",
    "nrp_core.commands.batch",
    "nrp_core.commands.match",
    "nrp_core.commands.evaluate",
    "nrp_core.commands.puzzle",
    "nrp_core.commands.train",
    "nrp_core.commands.predict",
]


@dataclass
class Context:
    """What a command may use besides its arguments: progress output and options."""

    json_output: bool = False
    quiet: bool = False
    started: float = field(default_factory=time.perf_counter)

    def progress(self, message: str) -> None:
        """One plain progress line on stderr (never stdout, which ``--json`` owns)."""
        if not self.quiet:
            print(f"[{time.perf_counter() - self.started:7.2f}s] {message}", file=sys.stderr, flush=True)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # usage errors: exit 2 with one 'error:' line
        self.print_usage(sys.stderr)
        fix = "" if "Fix:" in message else f". Fix: see '{self.prog} --help'."
        print(f"error: {message}{fix}", file=sys.stderr)
        raise SystemExit(2)


def build_parser() -> tuple[argparse.ArgumentParser, dict[str, Any]]:
    parser = _Parser(prog="nrp", description="Dense correspondences between non-rigid, partial 3D meshes.")
    parser.add_argument("--version", action="version", version=f"nrp {__version__}")
    parser.add_argument("--json", action="store_true", help="print one machine-readable JSON summary line on stdout")
    parser.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    parser.add_argument("--debug", action="store_true", help="show the traceback of internal failures")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    modules: dict[str, Any] = {}
    for mod_name in COMMAND_MODULES:
        mod = importlib.import_module(mod_name)
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP)
        p.add_argument("--json", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)
        mod.add_arguments(p)
        modules[mod.NAME] = mod
    return parser, modules


def main(argv: Sequence[str] | None = None) -> int:
    parser, modules = build_parser()
    args = parser.parse_args(argv)
    if not args.command:
        parser.print_help(sys.stderr)
        return 2
    ctx = Context(json_output=bool(getattr(args, "json", False)), quiet=args.quiet)
    try:
        with warnings.catch_warnings(record=True) as caught:  # mesh repairs, said once each
            warnings.simplefilter("always", MeshRepairWarning)
            result = modules[args.command].run(args, ctx) or {}
    except NRPInputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except NRPCancelled:
        print("error: cancelled", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        # a command that keeps partial results (batch: finished jobs) says so in INTERRUPTED
        default = "interrupted; no output was written"
        print(f"error: {getattr(modules[args.command], 'INTERRUPTED', default)}", file=sys.stderr)
        return 1
    except Exception as exc:  # internal failure: one line, traceback on request
        if args.debug:
            traceback.print_exc()
        print(
            f"error: internal failure in 'nrp {args.command}': {type(exc).__name__}: {exc}. "
            "Fix: rerun with --debug and report the traceback.",
            file=sys.stderr,
        )
        return 1
    code = int(result.pop("exit_code", 0)) if isinstance(result, dict) else 0
    result = flag_non_finite(result if isinstance(result, dict) else {})
    repairs = [str(w.message) for w in caught if issubclass(w.category, MeshRepairWarning)]
    result["warnings"] = list(dict.fromkeys(repairs)) + list(result.get("warnings", []))
    for message in result["warnings"]:
        print(f"warning: {message}", file=sys.stderr)
    if ctx.json_output:
        print(json.dumps({"command": args.command, "ok": code == 0, **result}, default=str, allow_nan=False))
    return code


if __name__ == "__main__":
    raise SystemExit(main())

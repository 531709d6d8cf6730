"""The ``cosim`` command line: ``paper``, ``run``, ``validate``, ``plot``, ``connect``,
``sweep``, ``crosscheck``, ``fmi-cross-check``.

Each subcommand lives in the command module of the room that owns its concern
(:mod:`cosim.engine.commands`, :mod:`cosim.study.commands`, :mod:`cosim.campaign.commands`) and
registers itself here through an ``add_*_parser(subparsers)`` function; this module only
builds the parser and turns errors into one clear line (a traceback with ``--debug``).
"""

from __future__ import annotations

import argparse
import sys

from . import __version__

__all__ = ["main", "build_parser"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cosim",
        description="Co-simulation of the IT2-AFSTC controller FMUs with the two-link arm: "
                    "the paper's study, SSP systems, FMU validation, plots and campaigns.",
    )
    parser.add_argument("--version", action="version", version=f"cosim {__version__}")
    parser.add_argument("--debug", dest="debug_global", action="store_true",
                        help="show tracebacks on errors (also accepted after the subcommand)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    from .campaign.commands import add_sweep_parser
    from .engine.commands import add_plot_parser, add_run_parser, add_validate_parser
    from .engine.connect import add_connect_parser
    from .engine.crosscheck import add_crosscheck_parser
    from .study.commands import add_paper_parser
    from .study.fmi_cross_check import add_fmi_cross_check_parser
    from .tune.commands import add_tune_parser

    add_paper_parser(sub)
    add_run_parser(sub)
    add_validate_parser(sub)
    add_plot_parser(sub)
    add_connect_parser(sub)
    add_sweep_parser(sub)
    add_crosscheck_parser(sub)
    add_fmi_cross_check_parser(sub)
    add_tune_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``cosim`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    args.debug = args.debug_global or getattr(args, "debug", False)
    handler = getattr(args, "handler", None) or args.func
    try:
        return int(handler(args) or 0)
    except KeyboardInterrupt:
        print("cosim: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # one clear line unless --debug
        if args.debug:
            raise
        print(f"cosim {args.command}: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    raise SystemExit(main())

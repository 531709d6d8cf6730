"""The study's subcommand: ``cosim paper`` (the paper's five runs, through FMUs or in-process).

``add_paper_parser(subparsers)`` registers the subcommand for :mod:`cosim.cli`; the handler
runs :func:`cosim.study.paper_fmu.run_paper_through_fmus` (default) or
:func:`cosim.study.experiments.run_paper_in_process` (``--in-process``), prints the paper's
claims and returns the exit status (1 when a run failed).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import Any

from .experiments import BEYOND_PAPER_RUNS, PAPER_RUNS, run_paper_in_process, study_options
from .paper_fmu import run_paper_through_fmus

__all__ = ["add_paper_parser", "add_paper_subcommand"]


def _run_through_fmus(args: argparse.Namespace) -> dict[str, Any]:
    return run_paper_through_fmus(
        args.out, t_end=args.t_end, ss_start=args.ss_start, fmu_dir=args.fmu_dir,
        algorithm=args.algorithm, figures=not args.no_figures, runs=_runs(args),
        progress=None if args.quiet else print, native=args.native,
    )


def _runs(args: argparse.Namespace):
    return PAPER_RUNS + BEYOND_PAPER_RUNS if getattr(args, "presets", False) else PAPER_RUNS


def _cmd_paper(args: argparse.Namespace, fmu_handler: Callable | None) -> int:
    if getattr(args, "in_process", False) and getattr(args, "native", False):
        print("cosim paper: error: --native and --in-process exclude each other (--native runs "
              "the native FMUs, --in-process no FMU)", file=sys.stderr)
        return 2
    try:  # every option checked before the first run
        args.t_end, args.ss_start = study_options(args.t_end, args.ss_start)
    except ValueError as exc:
        if getattr(args, "debug", False):
            raise
        print(f"cosim paper: error: {exc}", file=sys.stderr)
        return 2
    if getattr(args, "in_process", False):
        res = run_paper_in_process(
            args.out, t_end=args.t_end, ss_start=args.ss_start, runs=_runs(args),
            figures=not args.no_figures, progress=None if args.quiet else print,
        )
    else:
        res = (fmu_handler or _run_through_fmus)(args)
    for text, holds, detail in res["claims"]:
        if not args.quiet:
            print(f"[{'ok' if holds else 'FAIL'}] {text}: {detail}")
    for text, holds, detail in res.get("preset_claims", ()):
        if not args.quiet:
            print(f"[beyond the paper: {'ok' if holds else 'MISSED'}] {text}: {detail}")
    if not args.quiet:
        print(f"report: {res['report']}")
    failed = [n for n, m in res["metrics"].items() if m["status"] != "ok"]
    for n in failed:
        print(f"cosim paper: run {n} failed: {res['metrics'][n]['error']}")
    return 1 if failed else 0


def add_paper_parser(subparsers, fmu_handler: Callable | None = None):
    """Add ``paper`` to an ``argparse`` subparsers object.

    ``cosim paper [--out DIR] [--in-process | --native] [--t-end 20] [--ss-start 5]
    [--fmu-dir DIR] [--algorithm gauss-seidel|jacobi] [--presets] [--no-figures]
    [--quiet]``: through the
    FMUs by default (:func:`cosim.study.paper_fmu.run_paper_through_fmus`, building missing or
    stale FMUs), through the native FMUs with ``--native``, in-process with ``--in-process``
    (:func:`run_paper_in_process`). ``fmu_handler(args) ->
    dict`` replaces the FMU path (tests). Returns the new sub-parser. Both ``func`` and
    ``handler`` defaults are set to the command function.
    """
    p = subparsers.add_parser("paper", help="the paper's experiment (Figs 7-22, metrics, report)")
    p.add_argument("--in-process", action="store_true",
                   help="run the monolithic in-process loop (no FMUs)")
    p.add_argument("--out", default="results/paper", help="output folder (default results/paper)")
    p.add_argument("--fmu-dir", default=None,
                   help="folder of the FMUs; missing or stale ones are built (default dist/)")
    p.add_argument("--native", action="store_true",
                   help="run the native (C) FMI 2.0 FMUs of FMU_DIR/native/ (built there when "
                        "missing or stale) instead of the pythonfmu ones")
    p.add_argument("--algorithm", choices=("gauss-seidel", "jacobi"), default="gauss-seidel",
                   help="master algorithm for the FMU runs (default gauss-seidel)")
    p.add_argument("--t-end", type=float, default=20.0, help="run length (s), default 20")
    p.add_argument("--ss-start", type=float, default=None,
                   help="steady-state window start (s), default min(5, t_end / 4)")
    p.add_argument("--presets", action="store_true",
                   help="also run this project's presets beyond the paper (IT2-AFSTC-smooth, "
                        "-smooth-noise, -robust-G), reported apart from the paper's runs")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true")

    def handler(args: argparse.Namespace) -> int:
        return _cmd_paper(args, fmu_handler)

    p.set_defaults(func=handler, handler=handler)
    return p


#: Alias of :func:`add_paper_parser`.
add_paper_subcommand = add_paper_parser

"""The study's subcommand: ``cosim paper`` (the paper's five runs and the presets beyond the
paper, through FMUs, each in a crash-isolating child process, or in-process).

``add_paper_parser(subparsers)`` registers the subcommand for :mod:`cosim.cli`; the handler
runs :func:`cosim.study.paper_fmu.run_paper_through_fmus` (default) or
:func:`cosim.study.experiments.run_paper_in_process` (``--in-process``), prints the paper's
claims and returns the exit status (1 when a run failed).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable
from typing import Any

__all__ = ["add_paper_parser", "add_paper_subcommand", "IsolatedRunner"]


def _run_through_fmus(args: argparse.Namespace) -> dict[str, Any]:
    from .paper_fmu import run_paper_through_fmus

    runner = IsolatedRunner()
    try:
        return run_paper_through_fmus(
            args.out, t_end=args.t_end, ss_start=args.ss_start, fmu_dir=args.fmu_dir,
            algorithm=args.algorithm, figures=not args.no_figures, runs=_runs(args),
            progress=None if args.quiet else print, native=args.native,
            fmi=getattr(args, "fmi", 2), runner=runner,
        )
    finally:
        runner.close()


class IsolatedRunner:
    """The co-simulations of ``cosim paper`` in a crash-isolating child process, as ``cosim
    run`` (:class:`cosim.engine.isolate.RunChild`: one child for the runs while they
    succeed, a fresh one after a failure): an FMU that crashes or hangs fails its run (every
    row up to the last completed step kept), not the command; Ctrl-C or SIGTERM end the
    command (``KeyboardInterrupt``). Call it as ``runner(ssp, master_args, run_args)``."""

    def __init__(self) -> None:
        from ..engine.isolate import RunChild

        self.child = RunChild()

    def __call__(self, ssp: Any, master_args: dict[str, Any], run_args: dict[str, Any]) -> Any:
        res = self.child.run(ssp, master_args, run_args)
        if res.status == "interrupted":
            raise KeyboardInterrupt
        return res

    def close(self) -> None:
        """End the child and remove its folder."""
        self.child.close()


def _runs(args: argparse.Namespace):
    """The paper's runs, and the presets beyond the paper unless ``--no-presets`` (each
    preset has its own FMU in both kinds, so ``--native`` runs them too)."""
    from .experiments import BEYOND_PAPER_RUNS, PAPER_RUNS

    if getattr(args, "no_presets", False):
        return PAPER_RUNS
    return PAPER_RUNS + BEYOND_PAPER_RUNS


def _run(args: argparse.Namespace, fmu_handler: Callable | None) -> dict[str, Any]:
    if getattr(args, "in_process", False):
        from .experiments import run_paper_in_process

        return run_paper_in_process(
            args.out, t_end=args.t_end, ss_start=args.ss_start, runs=_runs(args),
            figures=not args.no_figures, progress=None if args.quiet else print,
        )
    return (fmu_handler or _run_through_fmus)(args)


def _cmd_paper(args: argparse.Namespace, fmu_handler: Callable | None) -> int:
    from .experiments import study_options

    if getattr(args, "in_process", False) and getattr(args, "native", False):
        print("cosim paper: error: --native and --in-process exclude each other (--native runs "
              "the native FMUs, --in-process no FMU)", file=sys.stderr)
        return 2
    if getattr(args, "fmi", 2) == 3 and not getattr(args, "native", False):
        print("cosim paper: error: --fmi 3 needs --native (the FMI 3.0 FMUs are the native "
              "ones)", file=sys.stderr)
        return 2
    # the FMU folder the user typed, resolved here: the native build runs in the checkout
    if args.fmu_dir is not None:
        args.fmu_dir = os.path.abspath(args.fmu_dir)
    try:  # every option checked before the first run
        args.t_end, args.ss_start = study_options(args.t_end, args.ss_start)
    except ValueError as exc:
        if getattr(args, "debug", False):
            raise
        print(f"cosim paper: error: {exc}", file=sys.stderr)
        return 2
    from ..engine.interrupt import sigterm_as_interrupt

    with sigterm_as_interrupt():
        res = _run(args, fmu_handler)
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
    [--fmu-dir DIR] [--algorithm gauss-seidel|jacobi] [--no-presets] [--no-figures]
    [--quiet]``: the paper's runs and the presets beyond the paper (``--no-presets``: the
    paper's only), through the FMUs by default
    (:func:`cosim.study.paper_fmu.run_paper_through_fmus`, building missing or stale FMUs, each
    run in a crash-isolating child process as ``cosim run``), through the native FMUs with
    ``--native``, in-process with ``--in-process`` (:func:`run_paper_in_process`).
    ``fmu_handler(args) -> dict`` replaces the FMU path (tests). Returns the new sub-parser.
    Both ``func`` and ``handler`` defaults are set to the command function.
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
    p.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                   help="with --native: FMI version of the native FMUs (3: FMU_DIR/native-fmi3/)")
    p.add_argument("--algorithm", choices=("gauss-seidel", "jacobi"), default="gauss-seidel",
                   help="master algorithm for the FMU runs (default gauss-seidel)")
    p.add_argument("--t-end", type=float, default=20.0, help="run length (s), default 20")
    p.add_argument("--ss-start", type=float, default=None,
                   help="steady-state window start (s), default min(5, t_end / 4)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--presets", action="store_true",
                   help="run this project's presets beyond the paper (IT2-AFSTC-smooth, "
                        "-smooth-noise, -robust-G) too, reported beside the paper's runs and "
                        "marked as beyond the paper (the default)")
    g.add_argument("--no-presets", action="store_true",
                   help="run the paper's five runs only")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true")

    def handler(args: argparse.Namespace) -> int:
        return _cmd_paper(args, fmu_handler)

    p.set_defaults(func=handler, handler=handler)
    return p


#: Alias of :func:`add_paper_parser`.
add_paper_subcommand = add_paper_parser

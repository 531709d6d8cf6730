"""The tuner's subcommand: ``cosim tune SPEC.toml --out DIR``.

``add_tune_parser(subparsers)`` registers it for :mod:`cosim.cli`; :func:`cmd_tune` runs the
tuning and returns the exit status (2 for a tuning that cannot start, 130 when interrupted).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ..campaign.commands import add_cluster_options

__all__ = ["add_tune_parser", "cmd_tune"]


def add_tune_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``cosim tune`` (handler :func:`cmd_tune` stored as ``func``)."""
    p = subparsers.add_parser(
        "tune", help="tune a controller for a plant and sensor, robust over draws",
        description="Search the controller's parameters ([tune.space]) for the goal "
                    "([tune.goal]) over uncertainty draws, on a local dask cluster or an "
                    "existing scheduler; writes best.toml, trials.csv, validation.csv and "
                    "report.md; study.journal keeps the state (--resume).")
    p.add_argument("spec", help="tuning spec (TOML with a [tune] table)")
    p.add_argument("--out", required=True, help="output folder")
    add_cluster_options(p)
    p.add_argument("--resume", action="store_true",
                   help="continue the tuning in --out (same spec; --trials may grow)")
    p.add_argument("--trials", type=int, default=None,
                   help="trial budget (overrides [tune] trials; >= 1)")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    p.set_defaults(func=cmd_tune)
    return p


def cmd_tune(args: argparse.Namespace) -> int:
    """Handler of ``cosim tune``: 0 when the budget is reached, 2 when the tuning cannot
    start (spec, FMUs, folder), 130 when interrupted (continue with --resume)."""
    from ..engine.interrupt import sigterm_as_interrupt

    if args.workers is not None and args.workers < 1:
        print(f"cosim tune: error: --workers = {args.workers}: must be >= 1", file=sys.stderr)
        return 2
    if args.trials is not None and args.trials < 1:
        print(f"cosim tune: error: --trials = {args.trials}: must be >= 1", file=sys.stderr)
        return 2
    with sigterm_as_interrupt():
        return _tune(args)


def _tune(args: argparse.Namespace) -> int:
    from ..campaign.spec import CampaignError
    from .spec import load_tune_spec

    try:
        spec = load_tune_spec(args.spec)  # a spec error before the heavy imports
        from .tuner import run_tune

        run_tune(spec, args.out, workers=args.workers, scheduler=args.scheduler,
                 resume=args.resume, trials=args.trials, quiet=args.quiet)
    except (CampaignError, OSError) as e:
        if getattr(args, "debug", False):
            raise
        print(f"cosim tune: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        from pathlib import Path

        from .search import study_file

        where = study_file(Path(args.out)) or Path(args.out)
        print(f"cosim tune: interrupted; the finished trials are in {where}; "
              "continue with --resume", file=sys.stderr)
        return 130
    return 0

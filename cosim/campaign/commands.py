"""The campaigns' subcommand: ``cosim sweep SPEC.toml --out DIR``.

``add_sweep_parser(subparsers)`` registers it for :mod:`cosim.cli`; :func:`cmd_sweep` runs the
campaign and returns the exit status (2 for a campaign that cannot start, 1 when incomplete,
130 when interrupted).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

__all__ = ["add_cluster_options", "add_sweep_parser", "cmd_sweep"]


def add_cluster_options(p: argparse.ArgumentParser) -> None:
    """``--workers N | --scheduler ADDRESS``: where a campaign's (or a tuning's) runs go."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=None,
                   help="worker processes of the local cluster (default: the core count)")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="submit to an existing dask scheduler, e.g. tcp://host:8786")


def add_sweep_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``cosim sweep`` (handler :func:`cmd_sweep` stored as ``func``)."""
    p = subparsers.add_parser(
        "sweep", help="run a parameter campaign (grids, random draws) on dask",
        description="Run a campaign spec (TOML): one co-simulation per grid point and random "
                    "draw, on a local dask cluster or an existing scheduler; writes "
                    "results.csv/.npz, campaign.json and report.md with figures.")
    p.add_argument("spec", help="campaign spec (TOML)")
    p.add_argument("--out", required=True, help="output folder")
    add_cluster_options(p)
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted campaign in --out (same spec only)")
    p.add_argument("--fmu-dir", default=None,
                   help="folder with the FMUs (overrides [system] fmu_dir)")
    p.add_argument("--no-report", action="store_true", help="skip report.md and figures")
    p.add_argument("--check", action="store_true",
                   help="expand and validate the runs, print the count, run nothing")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    p.set_defaults(func=cmd_sweep)
    return p


def cmd_sweep(args: argparse.Namespace) -> int:
    """Handler of ``cosim sweep``: 0 when every run finished (whatever its status), 2 when
    the campaign cannot start."""
    from ..engine.interrupt import sigterm_as_interrupt
    from .execute import prepare, run_campaign  # dask, scipy: only when sweeping
    from .spec import load_spec

    with sigterm_as_interrupt():  # the cluster and the children are shut down
        return _sweep(args, prepare, run_campaign, load_spec)


def _sweep(args: argparse.Namespace, prepare: Any, run_campaign: Any, load_spec: Any) -> int:
    from .spec import CampaignError, name_spec_file

    try:
        spec = load_spec(args.spec, fmu_dir=args.fmu_dir)
        if args.check:
            runs, _, _ = prepare(spec, build=False)  # --check writes nothing
            print(f"{spec.name}: {len(runs)} runs, spec hash {spec.spec_hash[:12]}: ok")
            return 0
        meta = run_campaign(spec, args.out, workers=args.workers, scheduler=args.scheduler,
                            resume=args.resume, quiet=args.quiet, report=not args.no_report)
    except (CampaignError, OSError) as e:
        if getattr(args, "debug", False):
            raise
        print(f"cosim sweep: error: {name_spec_file(str(e), args.spec)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"cosim sweep: interrupted; the rows written so far are in {args.out}; "
              "continue with --resume", file=sys.stderr)
        return 130
    return 0 if meta.get("complete") else 1

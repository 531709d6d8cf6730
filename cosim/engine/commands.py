"""CLI subcommands of the master: ``run``, ``validate``, ``plot``.

Each ``add_*_parser(subparsers)`` registers one subcommand whose handler is stored as
``func`` (``args.func(args) -> int`` exit code).  Errors are one clear line on stderr (exit 2
for a system that cannot start, 1 for a failed run or validation problems) unless ``--debug``
is given, which re-raises with the traceback.

    cosim run SYSTEM.ssp --stop-time T --step H [--param Comp.var=value ...]
              [--algorithm gauss-seidel|jacobi] [--order A,B,C] [--multiple Comp=m ...]
              [--record Comp.var ...] [--decimate N] [--allow-loops] --out DIR
    cosim validate FMU...
    cosim plot RESULT.csv [VARS...] [--out FILE.png]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

__all__ = ["add_run_parser", "add_validate_parser", "add_plot_parser", "parse_assignments",
           "cmd_run", "cmd_validate", "cmd_plot"]


def _add_debug(p: argparse.ArgumentParser) -> None:
    p.add_argument("--debug", action="store_true", help="show tracebacks")


def parse_assignments(items: list[str] | None, what: str = "--param") -> dict[str, str]:
    """``["Comp.var=value", ...]`` -> dict (values stay strings; the master converts them)."""
    out: dict[str, str] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"{what} {item!r}: expected NAME=VALUE")
        out[key.strip()] = value.strip()
    return out


def _fail(args: argparse.Namespace, e: BaseException, code: int) -> int:
    if getattr(args, "debug", False):
        raise e
    msg = str(e).strip() or e.__class__.__name__
    first, *rest = msg.splitlines()
    print(f"cosim {args.command}: error: {first}", file=sys.stderr)
    for line in rest:
        print(f"  {line}", file=sys.stderr)
    return code


def add_run_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``cosim run``."""
    p = subparsers.add_parser("run", help="co-simulate an SSP system with the fmpy master",
                              description="Run an SSP 1.0 system (.ssp archive, folder or .ssd) "
                                          "with fixed communication steps t_k = k h.")
    p.add_argument("system", help="SSP archive, folder with SystemStructure.ssd, or .ssd file")
    p.add_argument("--stop-time", type=float, default=None,
                   help="end time in s (default: the SSD's DefaultExperiment)")
    p.add_argument("--step", type=float, required=True, help="communication step h in s")
    p.add_argument("--param", action="append", metavar="COMP.VAR=VALUE",
                   help="parameter or start value (repeatable)")
    p.add_argument("--algorithm", choices=["gauss-seidel", "jacobi"], default="gauss-seidel")
    p.add_argument("--order", default=None,
                   help="Gauss-Seidel order, comma separated (default: from dependencies)")
    p.add_argument("--multiple", action="append", metavar="COMP=M",
                   help="step component COMP every M-th period with step M h (repeatable)")
    p.add_argument("--record", nargs="+", default=None, metavar="COMP.VAR",
                   help="variables to record (default: every output)")
    p.add_argument("--decimate", type=int, default=1, help="record every N-th step")
    p.add_argument("--allow-loops", action="store_true",
                   help="run Gauss-Seidel despite an algebraic loop (broken at the order)")
    p.add_argument("--out", required=True, help="output folder (result.csv/.npz/.json)")
    p.add_argument("--name", default="result", help="file stem of the outputs")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_debug(p)
    p.set_defaults(func=cmd_run)
    return p


def cmd_run(args: argparse.Namespace) -> int:
    """Handler of ``cosim run``."""
    from .master import Master, MasterError
    from .results import write_run
    from .safe_archive import ArchiveError, UnsafeXMLError
    from .ssp import SSPError, read_system

    try:
        params = parse_assignments(args.param)
        multiples = {k: int(v) for k, v in parse_assignments(args.multiple, "--multiple").items()}
        system = read_system(args.system)
        order = [o for o in args.order.split(",") if o.strip()] if args.order else None
        master = Master(system, step=args.step, algorithm=args.algorithm, order=order,
                        multiples=multiples, allow_algebraic_loops=args.allow_loops)
        for line in master.timing_report():  # the order and every delay, before stepping
            if line.startswith("warning:"):
                print(f"cosim run: {line}", file=sys.stderr)
            elif not args.quiet:
                print(f"cosim run: {line}")
        res = master.run(stop_time=args.stop_time, params=params, record=args.record,
                         decimate=args.decimate, quiet=args.quiet)
    except (MasterError, SSPError, ArchiveError, UnsafeXMLError, ValueError, OSError) as e:
        return _fail(args, e, 2)
    paths = write_run(res, args.out, args.name,
                      extra={"system": str(args.system), "params": params})
    if not res.ok:
        print(f"cosim run: error: {res.error.splitlines()[0]}", file=sys.stderr)
        for line in res.error.splitlines()[1:]:
            print(f"  {line}", file=sys.stderr)
        print(f"cosim run: {len(res.data)} rows recorded before the failure -> {paths['csv']}",
              file=sys.stderr)
        return 1
    if not args.quiet:
        print(f"{res.steps} steps in {res.wall_s:.3f} s "
              f"({res.wall_s / max(res.steps, 1) * 1e6:.1f} us/step), order "
              f"{','.join(res.order)} [{res.algorithm}] -> {paths['csv']}")
    return 0


def add_validate_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``cosim validate``."""
    p = subparsers.add_parser("validate", help="validate FMUs (fmpy + project checks)")
    p.add_argument("fmus", nargs="+", help="FMU files")
    _add_debug(p)
    p.set_defaults(func=cmd_validate)
    return p


def cmd_validate(args: argparse.Namespace) -> int:
    """Handler of ``cosim validate``: exit 1 when any FMU has a problem (warnings, e.g. a
    variable without a unit, are printed but do not fail)."""
    from .validate import format_problems, validate_fmu

    bad = 0
    for f in args.fmus:
        try:
            problems = validate_fmu(f)
        except Exception as e:  # pragma: no cover - defensive
            return _fail(args, e, 2)
        print(format_problems(f, problems))
        bad += any(p.severity != "warning" for p in problems)
    return 1 if bad else 0


def add_plot_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``cosim plot``."""
    p = subparsers.add_parser("plot", help="plot variables of a result CSV/npz to PNG")
    p.add_argument("result", help="result.csv or result.npz")
    p.add_argument("variables", nargs="*", help="variables (default: all, at most 12)")
    p.add_argument("--out", default=None, help="PNG file (default: next to the result)")
    _add_debug(p)
    p.set_defaults(func=cmd_plot)
    return p


def cmd_plot(args: argparse.Namespace) -> int:
    """Handler of ``cosim plot``: one panel per variable, shared time axis."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from .results import read_result

        data = read_result(args.result)
        names = [n for n in data.dtype.names if n != "time"]
        wanted = args.variables or names[:12]
        missing = [v for v in wanted if v not in names]
        if missing:
            raise ValueError(f"{args.result}: no variable {missing[0]!r} "
                             f"(have: {', '.join(names[:8])}{', ...' if len(names) > 8 else ''})")
        out = Path(args.out) if args.out else Path(args.result).with_suffix(".png")
        fig, axes = plt.subplots(len(wanted), 1, sharex=True, squeeze=False,
                                 figsize=(8, 1.8 * len(wanted) + 0.6))
        for ax, v in zip(axes[:, 0], wanted):
            ax.plot(data["time"], data[v], lw=0.8)
            ax.set_ylabel(v, fontsize=8)
            ax.grid(True, lw=0.3)
        axes[-1, 0].set_xlabel("time [s]")
        fig.tight_layout()
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=120)
        plt.close(fig)
    except (OSError, ValueError, KeyError) as e:
        return _fail(args, e, 2)
    print(out)
    return 0

"""CLI subcommands of the master: ``run``, ``validate``, ``plot``.

Each ``add_*_parser(subparsers)`` registers one subcommand whose handler is stored as
``func`` (``args.func(args) -> int`` exit code).  Errors are one clear line on stderr (exit 2
for a system that cannot start, 1 for a failed run or validation problems) unless ``--debug``
is given, which re-raises with the traceback.

    cosim run SYSTEM.ssp --stop-time T --step H [--param Comp.var=value ...]
              [--algorithm gauss-seidel|jacobi] [--order A,B,C] [--multiple Comp=m ...]
              [--record Comp.var ...] [--decimate N] [--allow-loops] [--timeout S] --out DIR
    cosim validate FMU...
    cosim plot RESULT.csv [VARS...] [--overlay [OUTPUT ...]] [--out FILE.png]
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
    p.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="wall-time limit of the run in s (default 3600): the run is killed "
                        "and what it recorded is written, marked partial")
    p.add_argument("--out", required=True, help="output folder (result.csv/.npz/.json)")
    p.add_argument("--name", default="result", help="file stem of the outputs")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_debug(p)
    p.set_defaults(func=cmd_run)
    return p


def _print_timing(args: argparse.Namespace, start: dict[str, Any]) -> None:
    """The order and every delayed connection, printed before stepping (warnings on stderr)."""
    for line in start.get("timing", ()):
        if line.startswith("warning:"):
            print(f"cosim run: {line}", file=sys.stderr)
        elif not args.quiet:
            print(f"cosim run: {line}")


def cmd_run(args: argparse.Namespace) -> int:
    """Handler of ``cosim run``.

    The output folder is checked (and a previous run's files removed) before anything runs;
    the co-simulation runs in a child process (:func:`cosim.engine.isolate.run_isolated`), so
    an FMU that crashes, exits or hangs, a timeout, Ctrl-C or SIGTERM still leave the rows
    recorded so far, written and marked partial (exit 1; 130 when interrupted).
    """
    import math

    from .bounds import check_positive_int
    from .interrupt import sigterm_as_interrupt
    from .isolate import DEFAULT_TIMEOUT, run_isolated
    from .master import MasterError
    from .results import prepare_output, write_run
    from .safe_archive import ArchiveError, UnsafeXMLError
    from .ssp import SSPError, read_system

    with sigterm_as_interrupt():
        try:
            timeout = DEFAULT_TIMEOUT if args.timeout is None else float(args.timeout)
            if not (math.isfinite(timeout) and 0 < timeout <= 7 * 86400):
                raise ValueError(f"--timeout {args.timeout!r}: must be in (0, 604800] s")
            params = parse_assignments(args.param)
            multiples = {k: check_positive_int(v, f"--multiple {k}", 10**6)
                         for k, v in parse_assignments(args.multiple, "--multiple").items()}
            check_positive_int(args.decimate, "--decimate")
            prepare_output(args.out, args.name)
            read_system(args.system)  # refuse a bad system here, before the child starts
            order = [o for o in args.order.split(",") if o.strip()] if args.order else None
            res = run_isolated(
                args.system,
                {"step": args.step, "algorithm": args.algorithm, "order": order,
                 "multiples": multiples, "allow_algebraic_loops": args.allow_loops},
                {"stop_time": args.stop_time, "params": params, "record": args.record,
                 "decimate": args.decimate, "quiet": args.quiet},
                timeout=timeout, on_start=lambda start: _print_timing(args, start))
        except (MasterError, SSPError, ArchiveError, UnsafeXMLError, ValueError,
                OSError) as e:
            return _fail(args, e, 2)
        except KeyboardInterrupt:
            print("cosim run: interrupted before the run started; nothing written",
                  file=sys.stderr)
            return 130
        try:
            paths = write_run(res, args.out, args.name,
                              extra={"system": str(args.system), "params": params})
        except KeyboardInterrupt:  # a second signal while writing: the renames keep it whole
            paths = write_run(res, args.out, args.name,
                              extra={"system": str(args.system), "params": params})
    if not res.ok:
        lines = (res.error or res.status).splitlines()
        print(f"cosim run: error: {lines[0]}", file=sys.stderr)
        for line in lines[1:]:
            print(f"  {line}", file=sys.stderr)
        print(f"cosim run: {len(res.data)} rows recorded before the end (marked partial) -> "
              f"{paths['csv']}", file=sys.stderr)
        return 130 if res.status == "interrupted" else 1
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
    from .validate import Problem, format_problems, validate_fmu

    bad = 0
    for f in args.fmus:  # every file is checked and reported, whatever the others give
        try:
            problems = validate_fmu(f)
        except Exception as e:  # an unforeseen failure is this file's problem, not the run's
            if getattr(args, "debug", False):
                raise
            msg = (str(e).strip() or type(e).__name__).splitlines()[0]
            problems = [Problem("cosim", f"{f}: cannot be validated ({msg})")]
        print(format_problems(f, problems), flush=True)
        bad += any(p.severity != "warning" for p in problems)
    return 1 if bad else 0


def add_plot_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``cosim plot``."""
    p = subparsers.add_parser("plot", help="plot variables of a result CSV/npz to PNG")
    p.add_argument("result", help="result.csv or result.npz")
    p.add_argument("variables", nargs="*", help="variables (default: all, at most 12)")
    p.add_argument("--overlay", nargs="*", default=None, metavar="OUTPUT",
                   help="each output (default: every one with a reference) over its "
                        "reference, Comp.NAME[i] with X.NAME_ref[i], and the error beside it")
    p.add_argument("--out", default=None, help="PNG file (default: next to the result)")
    _add_debug(p)
    p.set_defaults(func=cmd_plot)
    return p


def cmd_plot(args: argparse.Namespace) -> int:
    """Handler of ``cosim plot``: one panel per variable, shared time axis; with
    ``--overlay`` one row per output over its reference, the error beside it
    (:mod:`cosim.engine.plot`)."""
    try:
        from .plot import MAX_PANELS, overlay_figure, panels_figure, reference_pairs, save_png
        from .results import read_result

        data = read_result(args.result)
        names = [n for n in data.dtype.names if n != "time"]
        overlay = args.overlay is not None
        wanted = (args.overlay or args.variables) if overlay else args.variables
        missing = [v for v in wanted if v not in names]
        if missing:
            raise ValueError(f"{args.result}: no variable {missing[0]!r} "
                             f"(have: {', '.join(names[:8])}{', ...' if len(names) > 8 else ''})")
        out = Path(args.out) if args.out else Path(args.result).with_suffix(".png")
        if out.is_dir():
            raise ValueError(f"--out {out}: is a folder, expected a .png file name")
        if overlay:
            pairs = reference_pairs(names, wanted)[:MAX_PANELS]
            if not pairs:
                raise ValueError(f"{args.result}: --overlay found no output with a recorded "
                                 "reference (an output NAME pairs with a column X.NAME_ref)")
            fig = overlay_figure(data, pairs)
        else:
            fig = panels_figure(data, wanted or names[:MAX_PANELS])
        save_png(fig, out)
    except (OSError, ValueError, KeyError) as e:
        return _fail(args, e, 2)
    print(out)
    return 0

"""``python -m bench [--out FILE] [--only GROUP ...] [--repeats N]``: run the benchmarks.

A case is ``(name, fn, n_inner)``: one call of ``fn`` performs ``n_inner`` of the named
operations. It is timed as the median over ``repeats`` of (time of a batch of calls) / (calls x
n_inner), the batch size chosen so that a batch lasts about 0.1 s. A case with a peer (the same
work done by another library) has the peer timed in the same run and the ratio reported; a case
without ``fn`` carries figures it measured itself. Prints a table and writes JSON (default
``bench/results.json``).
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import json
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

GROUPS = {
    "fuzzy": "bench.fuzzy_cases",
    "controller": "bench.controller_cases",
    "plant": "bench.plant_cases",
    "fmu": "bench.fmu_cases",
    "master": "bench.master_cases",
    "campaign": "bench.campaign_cases",
    "native": "bench.native_host_cases",
    "startup": "bench.startup_cases",
    "tune": "bench.tune_cases",
}


def time_call(fn, n_inner: int, repeats: int, batch_s: float = 0.1) -> float:
    """Median over ``repeats`` batches of the time of one operation, in microseconds."""
    t0 = time.perf_counter()
    fn()  # warm-up, and a first estimate of the cost of a call
    once = max(time.perf_counter() - t0, 1e-7)
    calls = max(1, int(batch_s / once))
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        samples.append((time.perf_counter() - t0) / (calls * n_inner) * 1e6)
    return statistics.median(samples)


def _normalise(case) -> dict:
    if isinstance(case, dict):
        return case
    name, fn, n_inner = case
    return {"name": name, "fn": fn, "n_inner": n_inner}


def load_cases(group: str, workdir: Path) -> list[dict]:
    """The cases of one group; ``cases(workdir)`` gets a scratch folder when it takes one."""
    cases = importlib.import_module(GROUPS[group]).cases
    takes_dir = len(inspect.signature(cases).parameters) > 0
    raw = cases(workdir / group) if takes_dir else cases()
    return [_normalise(c) for c in raw]


def run(groups: list[str], repeats: int, out: Path) -> dict:
    results = {"python": sys.version.split()[0], "machine": platform.machine(),
               "repeats": repeats, "cases": []}
    with tempfile.TemporaryDirectory() as tmp:
        for group in groups:
            try:
                cases = load_cases(group, Path(tmp))
            except ModuleNotFoundError as exc:
                print(f"[{group}] skipped: {exc}", file=sys.stderr)
                continue
            for case in cases:
                if "fn" not in case:  # a case that reports measured figures itself
                    results["cases"].append({"group": group, **case})
                    _print_row(group, case)
                    continue
                row = {"group": group, "name": case["name"],
                       "us": time_call(case["fn"], case["n_inner"], repeats)}
                if "peer" in case:
                    pname, pfn, pn = case["peer"]
                    row["peer"] = pname
                    row["peer_us"] = time_call(pfn, pn, repeats)
                    row["ratio"] = row["peer_us"] / row["us"]
                results["cases"].append(row)
                _print_row(group, row)
    if "fuzzy" in groups:
        from bench.fuzzy_cases import iteration_counts

        results["iterations_81_rules"] = iteration_counts()
        print(f"median iterations (81 rules): {results['iterations_81_rules']}")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2))
    print(f"wrote {out}")
    return results


def _print_row(group: str, row: dict) -> None:
    if "us" not in row:
        extra = {k: v for k, v in row.items() if k not in ("group", "name")}
        print(f"{group:<10} {row['name']:<62} {extra}")
        return
    line = f"{group:<10} {row['name']:<62} {row['us']:>10.2f} us"
    if "peer_us" in row:
        line += f"   peer {row['peer_us']:>10.1f} us   ratio {row['ratio']:>7.1f}x"
    print(line)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench", description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("bench/results.json"))
    ap.add_argument("--only", nargs="*", choices=sorted(GROUPS), default=None)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args(argv)
    run(args.only or list(GROUPS), args.repeats, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Native FMUs against the pythonfmu FMUs, each pair measured in the same run.

``cases(workdir)`` returns the rows of ``python -m bench --only native``; run alone with
``python -m bench.native_host_cases``.

* one native IT2-AFSTC step (``bench.native_cases.native_controller_step_cases`` when that
  module is there: its rows are passed on as they are);
* the paper IT2-AFSTC run, 20 s at 1 ms, under this project's master through the native FMUs
  and through the pythonfmu FMUs (``Master.run`` stepping loop, median of ``repeats``; and the
  processor time of the whole ``run`` call, which a loaded machine does not inflate);
* the same native run under this master with its C loop (``cosim.engine.cloop``) and with its
  generated Python loop, against the C host below, interleaved in one run (processor times:
  the master's per-core throughput as a fraction of the C host's);
* the pure C loop: the plain C host ``tests/c_host/loop_host.c`` (no Python in the process)
  on the native FMUs, the same 20 s run with every Real output recorded and no CSV written
  (the host's own clocks, wall and processor time, around its stepping loop; and the whole
  process, start to exit);
* a campaign (``bench.campaign_cases.SPEC``: 16 runs x 10 s, 2 workers) with the native FMU
  folder against the same spec with the pythonfmu folder: runs per minute.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

__all__ = ["cases", "native_fmu_dir", "python_fmu_dir", "bench_paper_native",
           "bench_c_loop", "bench_master_loops", "bench_campaign_native"]

ROOT = Path(__file__).resolve().parents[1]
PAPER = ("IT2AFSTC", "TwoLinkArm", "Reference")


def python_fmu_dir(workdir: Path) -> Path:
    """The pythonfmu paper FMUs in ``workdir/fmus`` (built when missing)."""
    from bench.master_cases import build_paper_fmus

    return build_paper_fmus(Path(workdir) / "fmus")


def native_fmu_dir(workdir: Path, names: tuple[str, ...] = PAPER) -> Path:
    """The FMI 2.0 native FMUs ``names`` (default: the paper's) in ``workdir/fmus/native``
    (built when missing)."""
    out = Path(workdir) / "fmus"
    if not all((out / "native" / f"{n}.fmu").is_file() for n in names):
        subprocess.run([sys.executable, str(ROOT / "build_fmus.py"), "--native", "--fmi", "2",
                        "--only", *names, "--out", str(out)], check=True,
                       capture_output=True, text=True, cwd=ROOT)
    return out / "native"


def _master_wall(ssp: Path, t_end: float, h: float,
                 loop: str = "auto") -> tuple[float, float]:
    """(stepping wall time, processor time of the whole ``run`` call) in seconds."""
    from cosim.engine.master import Master

    m = Master(ssp, step=h, loop=loop)
    c0 = time.process_time()
    res = m.run(stop_time=t_end)
    cpu = time.process_time() - c0
    if not res.ok:
        raise RuntimeError(res.error)
    return res.wall_s, cpu


def bench_paper_native(workdir: Path, t_end: float = 20.0, h: float = 1e-3,
                       repeats: int = 3) -> dict[str, Any]:
    """The paper run under this master, native FMUs vs pythonfmu FMUs (medians, seconds)."""
    from bench.master_cases import paper_ssp

    workdir = Path(workdir)
    ssp_n = paper_ssp(workdir / "paper_native", "IT2-AFSTC", native_fmu_dir(workdir))
    ssp_p = paper_ssp(workdir / "paper_python", "IT2-AFSTC", python_fmu_dir(workdir))
    nat, py, nat_cpu, py_cpu = [], [], [], []
    for _ in range(repeats):  # interleaved: both see the same machine load
        w, c = _master_wall(ssp_n, t_end, h)
        nat.append(w)
        nat_cpu.append(c)
        w, c = _master_wall(ssp_p, t_end, h)
        py.append(w)
        py_cpu.append(c)
    n, p = statistics.median(nat), statistics.median(py)
    periods = int(round(t_end / h))
    return {"native_s": round(n, 4), "pythonfmu_s": round(p, 4), "speedup": round(p / n, 2),
            "native_cpu_s": round(statistics.median(nat_cpu), 4),
            "pythonfmu_cpu_s": round(statistics.median(py_cpu), 4),
            "native_us_per_period": round(n / periods * 1e6, 2),
            "native_range_s": [round(min(nat), 4), round(max(nat), 4)],
            "pythonfmu_range_s": [round(min(py), 4), round(max(py), 4)], "repeats": repeats}


def _support():
    tests = str(ROOT / "tests")
    if tests not in sys.path:
        sys.path.insert(0, tests)
    import _native_support

    return _native_support


def _c_host(workdir: Path, t_end: float, h: float, ssp: Path | None = None,
            params: dict[str, Any] | None = None) -> tuple[Path, Any]:
    """The native paper SSP (or ``ssp`` with ``params``) and a function running the C host
    once over ``t_end`` on it (its result: ``wall_s``, ``cpu_s`` of the stepping loop;
    RuntimeError when it fails)."""
    from bench.master_cases import paper_ssp

    ns = _support()
    workdir = Path(workdir)
    tag = "" if ssp is None else "_" + Path(ssp).stem
    if ssp is None:
        ssp = paper_ssp(workdir / "paper_native", "IT2-AFSTC", native_fmu_dir(workdir))
    host = ns.compile_host(workdir / "c_host")
    plan = workdir / f"c_loop_plan{tag}.txt"
    ns.write_plan(plan, ssp, steps=int(round(t_end / h)), step=h, params=params,
                  unzip_root=workdir / f"unzipped{tag}")

    def run() -> Any:
        r = ns.run_host([host], plan, timeout=120)
        if r.returncode != 0:
            raise RuntimeError(f"C host failed: {r.stderr[-2000:]}")
        return r

    return ssp, run


def bench_c_loop(workdir: Path, t_end: float = 20.0, h: float = 1e-3,
                 repeats: int = 5, ssp: Path | None = None,
                 params: dict[str, Any] | None = None) -> dict[str, Any]:
    """The C host on the native FMUs (the paper loop, or ``ssp`` with ``params``): stepping
    loop (host clock) and whole process."""
    _, run_host = _c_host(workdir, t_end, h, ssp, params)
    loop, cpu, proc = [], [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        r = run_host()
        proc.append(time.perf_counter() - t0)
        loop.append(r.wall_s)
        cpu.append(r.cpu_s)
    periods = int(round(t_end / h))
    return {"loop_s": round(statistics.median(loop), 4),
            "loop_cpu_s": round(statistics.median(cpu), 4),
            "process_s": round(statistics.median(proc), 4),
            "us_per_period": round(statistics.median(loop) / periods * 1e6, 3),
            "loop_range_s": [round(min(loop), 4), round(max(loop), 4)], "repeats": repeats}


def bench_master_loops(workdir: Path, t_end: float = 20.0, h: float = 1e-3,
                       repeats: int = 5) -> dict[str, Any]:
    """The native paper run under this master, C loop and Python loop, and in the C host,
    interleaved (medians; processor times of ``Master.run`` and of the host's stepping loop)."""
    ssp, run_host = _c_host(workdir, t_end, h)
    cpu: dict[str, list[float]] = {"c": [], "python": [], "host": []}
    for _ in range(repeats):
        for loop in ("c", "python"):
            cpu[loop].append(_master_wall(ssp, t_end, h, loop)[1])
        cpu["host"].append(run_host().cpu_s)
    med = {k: statistics.median(v) for k, v in cpu.items()}
    return {"c_loop_cpu_s": round(med["c"], 4), "python_loop_cpu_s": round(med["python"], 4),
            "c_host_cpu_s": round(med["host"], 4),
            "c_loop_vs_host_throughput": round(med["host"] / med["c"], 3),
            "python_loop_vs_host_throughput": round(med["host"] / med["python"], 3),
            "c_loop_speedup": round(med["python"] / med["c"], 2),
            "ranges_s": {k: [round(min(v), 4), round(max(v), 4)] for k, v in cpu.items()},
            "repeats": repeats}


def _campaign(fmu_dir: Path, out: Path, runs: int, stop: float, workers: int) -> dict:
    from bench.campaign_cases import SPEC
    from cosim.campaign.execute import make_client, run_campaign
    from cosim.campaign.spec import load_spec

    out.mkdir(parents=True, exist_ok=True)
    spec_path = out / "spec.toml"
    spec_path.write_text(SPEC.format(runs=runs, stop=stop, fmus=fmu_dir))
    spec = load_spec(spec_path)
    client, cluster = make_client(workers, None)
    try:
        client.wait_for_workers(workers, timeout=120)
        meta = run_campaign(spec, out / "run", client=client, quiet=True, report=False)
    finally:
        client.close()
        cluster.close()
    return meta


def bench_campaign_native(workdir: Path, runs: int = 16, stop: float = 10.0,
                          workers: int = 2) -> dict[str, Any]:
    """The same campaign spec on the native and on the pythonfmu FMU folder."""
    workdir = Path(workdir)
    mn = _campaign(native_fmu_dir(workdir), workdir / "campaign_native", runs, stop, workers)
    mp = _campaign(python_fmu_dir(workdir), workdir / "campaign_python", runs, stop, workers)
    return {"runs": runs, "stop_time": stop, "workers": workers,
            "native_runs_per_min": round(mn["runs_per_min"], 1),
            "pythonfmu_runs_per_min": round(mp["runs_per_min"], 1),
            "ratio": round(mn["runs_per_min"] / mp["runs_per_min"], 2),
            "native_statuses": mn["counts"], "pythonfmu_statuses": mp["counts"]}


def cases(workdir: Path | None = None) -> list[dict[str, Any]]:
    """Measured rows for ``python -m bench`` (the one-step rows are timed cases)."""
    workdir = Path(workdir) if workdir is not None else Path(tempfile.mkdtemp(prefix="bnat-"))
    rows: list[dict[str, Any]] = []
    try:
        from bench.native_cases import native_controller_step_cases
    except ImportError:
        native_controller_step_cases = None
    if native_controller_step_cases is not None:
        rows += list(native_controller_step_cases(workdir))
    rows.append({"name": "paper IT2-AFSTC 20 s @ 1 ms under this master: native vs pythonfmu "
                 "FMUs", **bench_paper_native(workdir)})
    rows.append({"name": "paper IT2-AFSTC 20 s @ 1 ms, C host + native FMUs (no Python)",
                 **bench_c_loop(workdir)})
    rows.append({"name": "paper IT2-AFSTC 20 s @ 1 ms, native FMUs: this master's C loop and "
                 "Python loop vs the C host (processor time)", **bench_master_loops(workdir)})
    rows.append({"name": "campaign 16 runs x 10 s IT2-AFSTC, 2 workers: native vs pythonfmu",
                 **bench_campaign_native(workdir)})
    return rows


if __name__ == "__main__":  # pragma: no cover - manual use
    import json

    with tempfile.TemporaryDirectory() as d:
        for row in cases(Path(d)):
            print(json.dumps({k: v for k, v in row.items() if not callable(v)}, default=str))

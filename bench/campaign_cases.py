"""Campaign throughput: the same campaign on a LocalCluster of 1 and of 2 workers.

``cases(workdir)`` returns measured rows (no ``fn``) for ``python -m bench``; run alone with
``python -m bench.campaign_cases [RUNS] [STOP_TIME]``.

Figures per worker count:

* ``runs_per_min``: runs finished per minute from the first submission to the last result
  (cluster start and the one-time worker setup - FMU bytes written, child process started,
  systems loaded - excluded and reported as ``setup_s``);
* ``overhead_pct``: (workers x run-phase wall time - sum of the co-simulation times) / sum of
  the co-simulation times, where a run's co-simulation time is its ``Master.run`` call
  (instantiate, initialise, step, free) measured inside the worker: everything the campaign
  adds on top - scheduling, the pipe to the child, metrics, classification, idle workers at
  the end - counted against it;
* ``overhead_ms_per_run``: the same excess per run in ms; ``in_worker_ms_per_run``: the part
  spent in the worker around ``Master.run`` (pipe round trip, metrics, status);
* ``speedup`` (2-worker row): runs_per_min(2) / runs_per_min(1) (target >= 1.7).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

__all__ = ["cases", "measure", "SPEC"]

ROOT = Path(__file__).resolve().parents[1]

SPEC = """
[campaign]
name = "bench"
seed = 5
samples = {runs}
stop_time = {stop}
step = 1e-3

[system]
paper_loop = true
controller = "IT2AFSTC"
fmu_dir = "{fmus}"

[fixed]
"Arm.coriolis_paper" = true

[random]
"Arm.q0[1]" = {{ dist = "uniform", low = -1.0, high = 1.0 }}
"Arm.q0[2]" = {{ dist = "uniform", low = -1.0, high = 1.0 }}
"""


def _fmus(workdir: Path) -> Path:
    out = workdir / "fmus"
    need = ("IT2AFSTC", "TwoLinkArm", "Reference")
    if not all((out / f"{n}.fmu").is_file() for n in need):
        subprocess.run([sys.executable, str(ROOT / "build_fmus.py"), "--only", *need, "--out",
                        str(out)], check=True, capture_output=True, cwd=ROOT)
    return out


def measure(workdir: str | Path, runs: int = 16, stop_time: float = 10.0,
            worker_counts: tuple[int, ...] = (1, 2)) -> list[dict[str, Any]]:
    """Run the benchmark campaign once per worker count; one dict of figures each."""
    from cosim.campaign.execute import make_client, run_campaign
    from cosim.campaign.spec import load_spec
    from cosim.campaign.table import read_table

    workdir = Path(workdir)
    spec_path = workdir / "bench_campaign.toml"
    spec_path.write_text(SPEC.format(runs=runs, stop=stop_time, fmus=_fmus(workdir)))
    spec = load_spec(spec_path)
    rows: list[dict[str, Any]] = []
    for n in worker_counts:
        client, cluster = make_client(n, None)
        try:
            client.wait_for_workers(n, timeout=120)
            meta = run_campaign(spec, workdir / f"campaign_w{n}", client=client, quiet=True,
                                report=False)
        finally:
            client.close()
            cluster.close()
        table = read_table(workdir / f"campaign_w{n}" / "results.csv")
        sim = sum(r["sim_s"] for r in table)
        wall_in = sum(r["wall_s"] for r in table)
        t = meta["run_phase_s"]
        excess = n * t - sim
        rows.append({
            "name": f"campaign {runs} runs x {stop_time:g} s IT2-AFSTC, {n} worker(s)",
            "workers": n,
            "runs_per_min": round(meta["runs_per_min"], 2),
            "run_phase_s": round(t, 3),
            "setup_s": round(meta["setup_s"], 3),
            "mean_sim_s": round(sim / len(table), 4),
            "overhead_pct": round(100.0 * excess / sim, 2),
            "overhead_ms_per_run": round(1e3 * excess / len(table), 2),
            "in_worker_ms_per_run": round(1e3 * (wall_in - sim) / len(table), 2),
            "worker_idle_pct": round(100.0 * (n * t - sum(meta.get("worker_busy_s", {})
                                                          .values())) / (n * t), 2),
            "mean_gap_ms": round(1e3 * (meta.get("mean_gap_between_runs_s") or 0.0), 2),
            "first_start_delay_ms": round(1e3 * meta.get("first_start_delay_s", 0.0), 1),
            "last_result_delay_ms": round(1e3 * meta.get("last_result_delay_s", 0.0), 1),
            "statuses": meta["counts"],
        })
    if len(rows) >= 2 and rows[0]["workers"] == 1:
        for r in rows[1:]:
            r["speedup"] = round(r["runs_per_min"] / rows[0]["runs_per_min"], 3)
            r["efficiency"] = round(r["speedup"] / r["workers"], 3)
    return rows


def cases(workdir: Path | None = None) -> list[dict[str, Any]]:
    """Measured rows for ``python -m bench`` (no ``fn``: printed as they are)."""
    if workdir is None:
        workdir = Path(tempfile.mkdtemp(prefix="bench_campaign_"))
    return measure(workdir)


if __name__ == "__main__":  # pragma: no cover
    import json

    args = sys.argv[1:]
    n_runs = int(args[0]) if args else 12
    stop = float(args[1]) if len(args) > 1 else 3.0
    with tempfile.TemporaryDirectory() as tmp:
        for row in measure(tmp, n_runs, stop):
            print(json.dumps(row))

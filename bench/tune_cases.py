"""Tuning throughput: ``cosim tune`` evaluations per minute on 2 workers, beside the C host.

``cases(workdir)`` returns measured rows (no ``fn``) for ``python -m bench --only tune``; run
alone with ``python -m bench.tune_cases``.

One short tuning of IT2-AFSTC on the paper's loop through the native FMI 2.0 FMUs (``TRIALS``
trials of ``DRAWS`` draws, ``STOP`` s at 1 ms, random search, absolute goal: no baseline
runs), on a LocalCluster of 2 workers, twice: without a sensor and with ``[tune.sensor]``
noise on the four measured channels (the native Sensor FMU between the arm and the
controller); every component is native, so each run steps in the master's C loop. Then, in
the same run, the plain C host (``tests/c_host/loop_host.c``, no Python) on the same native
FMUs over the same horizon, on the paper loop and on the noisy tuning's own system. Figures:

* ``evaluations_per_min``: runs (trial x draw) finished per minute of the search
  (``cosim.tune.search.run_search``'s timing: cluster start, FMU shipping and the validation
  excluded);
* ``per_worker``: that divided by the workers;
* ``c_host_runs_per_min_per_core``: 60 / (processor time of the C host's stepping loop for
  one run of the same system: with the Sensor for the noisy tuning), the ceiling of one core;
* ``fraction_of_c_host``: per_worker / c_host_runs_per_min_per_core.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

__all__ = ["cases", "measure", "SPEC"]

TRIALS, DRAWS, STOP, WORKERS = 40, 2, 10.0, 2

SPEC = """
[tune]
system = "paper"
controller = "IT2AFSTC"
fmu_dir = "{fmus}"
stop_time = {stop}
step = 1e-3
trials = {trials}
draws = {draws}
validation_draws = 2
seed = 3
sampler = "random"

[tune.space]
lam = [3.0, 8.0]
gamma_b = [50.0, 300.0, "log"]

[tune.fixed]
"Arm.coriolis_paper" = true

[tune.random]
"Arm.q0[1]" = {{ dist = "uniform", low = -0.5, high = 0.5 }}
"Arm.q0[2]" = {{ dist = "uniform", low = -0.5, high = 0.5 }}

[tune.goal]
rms_e_ss = 0.05
chattering = 1.0
tv_per_s = 100.0
{sensor}"""

#: The sensor noise per measured channel (the Sensor's noise_* parameters, in order).
NOISE = {"noise_q[1]": 2e-4, "noise_q[2]": 2e-4, "noise_dq[1]": 1e-3, "noise_dq[2]": 1e-3}
SENSOR = f"""
[tune.sensor]
noise_std = {list(NOISE.values())}
"""
#: The same sensor as values of the tuning system's components (for the C host), with the
#: spec's fixed plant setting.
SENSOR_PARAMS = {"Arm.coriolis_paper": True, "Sensor.seed": 1,
                 **{f"Sensor.{k}": v for k, v in NOISE.items()}}


def _tune_rate(fmus: Path, out: Path, sensor: bool) -> dict[str, Any]:
    from cosim.tune.tuner import run_tune

    out.mkdir(parents=True, exist_ok=True)
    spec = out / "spec.toml"
    spec.write_text(SPEC.format(fmus=fmus, stop=STOP, trials=TRIALS, draws=DRAWS,
                                sensor=SENSOR if sensor else ""))
    info = run_tune(spec, out / "run", workers=WORKERS, quiet=True)
    timing = info["timing"]
    evals = timing["trials_per_min"] * DRAWS
    return {"evaluations_per_min": round(evals, 1),
            "per_worker": round(evals / timing["workers"], 1),
            "search_s": round(timing["search_s"], 2), "workers": timing["workers"]}


def measure(workdir: str | Path) -> list[dict[str, Any]]:
    """The tuning rates without and with the native Sensor, and the C host's, one run."""
    from bench.native_host_cases import PAPER, bench_c_loop, native_fmu_dir

    workdir = Path(workdir)
    fmus = native_fmu_dir(workdir, (*PAPER, "Sensor"))
    plain = _tune_rate(fmus, workdir / "tune_plain", sensor=False)
    noisy = _tune_rate(fmus, workdir / "tune_sensor", sensor=True)
    host = bench_c_loop(workdir, t_end=STOP, repeats=3)
    # the C host on the noisy tuning's own system (its SSP, the sensor's noise and a seed)
    ssp = workdir / "tune_sensor" / "run" / "system"  # an SSP folder
    host_noisy = bench_c_loop(workdir, t_end=STOP, repeats=3, ssp=ssp, params=SENSOR_PARAMS)
    rows = []
    for label, r, h in (("native FMUs (C loop)", plain, host),
                        ("native FMUs + native Sensor (C loop)", noisy, host_noisy)):
        ceiling = 60.0 / h["loop_cpu_s"]
        rows.append({"name": f"cosim tune, {TRIALS} trials x {DRAWS} draws x {STOP:g} s, "
                             f"{WORKERS} workers, {label}", **r,
                     "c_host_runs_per_min_per_core": round(ceiling, 1),
                     "fraction_of_c_host": round(r["per_worker"] / ceiling, 3)})
    rows.append({"name": f"C host, the same {STOP:g} s run (stepping loop, processor time)",
                 **host})
    rows.append({"name": f"C host, the same {STOP:g} s run with the noisy Sensor (stepping "
                         "loop, processor time)", **host_noisy})
    return rows


def cases(workdir: Path | None = None) -> list[dict[str, Any]]:
    """Measured rows for ``python -m bench``."""
    workdir = Path(workdir) if workdir is not None else Path(tempfile.mkdtemp(prefix="btune-"))
    return measure(workdir)


if __name__ == "__main__":  # pragma: no cover - manual use
    import json

    with tempfile.TemporaryDirectory() as d:
        for row in cases(Path(d)):
            print(json.dumps(row, default=str))

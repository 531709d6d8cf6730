"""Benchmark cases: one controller doStep through FMI (fmpy ``FMU2Slave``).

``cases(tmpdir)`` builds the controller FMUs into ``tmpdir`` and returns
``(name, callable, n_inner)`` tuples: each call of ``callable()`` performs ``n_inner``
communication steps (set the 10 inputs, doStep, get u), so the cost of one step is the call's
time divided by ``n_inner``. The instances stay alive for the life of the process.
"""

from __future__ import annotations

import math
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

__all__ = ["cases"]

ROOT = Path(__file__).resolve().parents[1]
_INPUTS = ["q[1]", "q[2]", "dq[1]", "dq[2]", "q_ref[1]", "q_ref[2]", "dq_ref[1]", "dq_ref[2]",
           "ddq_ref[1]", "ddq_ref[2]"]
_KEEP: list = []


def _controller_case(fmu: Path, n_inner: int) -> Callable[[], None]:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu)),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    _KEEP.append(slave)
    vin = [vr[n] for n in _INPUTS]
    vout = [vr["u[1]"], vr["u[2]"]]
    h = 1e-3
    state = {"k": 0}
    set_real, do_step, get_real = slave.setReal, slave.doStep, slave.getReal

    def run() -> None:
        k = state["k"]
        for _ in range(n_inner):
            t = k * h
            s, c = math.sin(t), math.cos(t)
            set_real(vin, [1.2 * c, 0.4 + 0.3 * s, -1.2 * s, 0.3 * c, s, c, c, -s, -s, -c])
            do_step(t, h)
            get_real(vout)
            k += 1
        state["k"] = k

    return run


def cases(tmpdir: str | Path) -> list[tuple[str, Callable[[], None], int]]:
    """Build IT2AFSTC/FSTC/FSMC into ``tmpdir``; one doStep case per controller FMU."""
    out = Path(tmpdir)
    subprocess.run([sys.executable, str(ROOT / "build_fmus.py"), "--out", str(out), "--only",
                    "IT2AFSTC", "FSTC", "FSMC"], check=True, capture_output=True, cwd=ROOT)
    n_inner = 50
    return [(f"fmi_doStep_{name}", _controller_case(out / f"{name}.fmu", n_inner), n_inner)
            for name in ("IT2AFSTC", "FSTC", "FSMC")]


if __name__ == "__main__":  # quick manual run: median microseconds per doStep
    import statistics
    import tempfile
    import time

    with tempfile.TemporaryDirectory() as td:
        for name, fn, n in cases(td):
            fn()
            times = []
            for _ in range(30):
                t0 = time.perf_counter()
                fn()
                times.append((time.perf_counter() - t0) / n * 1e6)
            print(f"{name}: median {statistics.median(times):.1f} us per step")

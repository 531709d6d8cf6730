"""Benchmark cases: one native IT2-AFSTC control step (paper configuration), numpy as peer.

:func:`native_controller_step_cases` compiles the controller math (``fmu_controller/c/``) with
the test shim (``tests/native_controller/shim.c``) and times one step two ways, each with the
numpy :class:`~fmu_controller.controllers.Controller` step in the same run as its peer: a loop
in C (1000 steps per call: the step itself) and one ctypes call per step (what a Python caller
pays), and the C loop once more by process CPU time (robust on a loaded machine; a case
that carries its own figures). Mid-run state as in :mod:`bench.controller_cases`: 200
warm-up steps on the paper's reference, then steps at a fixed state.
"""

from __future__ import annotations

import ctypes
import importlib.util
import math
import sys
import time
from pathlib import Path

__all__ = ["cases", "native_controller_step_cases"]

_ROOT = Path(__file__).resolve().parents[1]


def _helpers():
    path = _ROOT / "tests" / "_native_controller.py"
    spec = importlib.util.spec_from_file_location("_native_controller_bench", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def _warm(step, h: float = 1e-3) -> None:
    x = [1.2, 0.4, 0.0, 0.0]
    for k in range(200):  # leave the start-up transient
        t = k * h
        step(t, x, [math.sin(t), math.cos(t), math.cos(t), -math.sin(t), -math.sin(t),
                    -math.cos(t)])


def native_controller_step_cases(workdir: Path | None = None, name: str = "IT2-AFSTC"):
    """Cases ``native step <name> (C loop)`` and ``(ctypes)``, the numpy step as peer."""
    import tempfile

    from fmu_controller.config import paper_config
    from fmu_controller.controllers import make_controller

    helpers = _helpers()
    cfg = paper_config(name)
    folder = Path(workdir or tempfile.mkdtemp()) / "native_controller_step"
    lib = helpers.build_library(cfg, folder)
    x = [1.2, 0.4, 0.0, 0.0]
    ref = [0.2, 0.98, 0.98, -0.2, -0.2, -0.98]
    h = 1e-3

    ctrl = make_controller(name)
    _warm(ctrl.step_values)
    numpy_state = {"t": ctrl.t}

    def numpy_step():
        numpy_state["t"] += h
        ctrl.step_values(numpy_state["t"], x, ref)

    loop = helpers.NativeController(lib, cfg)
    _warm(lambda t, xx, rr: loop.step(t, xx, rr))
    xa = (ctypes.c_double * 4)(*x)
    ra = (ctypes.c_double * 6)(*ref)
    n_loop = 1000

    def c_loop():
        if loop.lib.shim_time_steps(loop.buf, n_loop, 1, xa, ra, h):
            raise RuntimeError("a native step failed")

    one = helpers.NativeController(lib, cfg)
    _warm(lambda t, xx, rr: one.step(t, xx, rr))
    fail = (ctypes.c_double * 2)()
    shim_step = one.lib.shim_step
    one_state = {"t": one.outputs()["t"]}

    def ctypes_step():
        one_state["t"] += h
        if shim_step(one.buf, one_state["t"], xa, ra, fail):
            raise RuntimeError("a native step failed")

    # The same C loop timed by the process's CPU time (what the step costs when it has a core;
    # on a loaded machine the wall-clock figures above include waiting for one).
    cpu = helpers.NativeController(lib, cfg)
    _warm(lambda t, xx, rr: cpu.step(t, xx, rr))
    n_cpu = 20000
    t0 = time.process_time()
    if cpu.lib.shim_time_steps(cpu.buf, n_cpu, 1, xa, ra, h):
        raise RuntimeError("a native step failed")
    cpu_us = (time.process_time() - t0) / n_cpu * 1e6
    t0 = time.process_time()
    for _ in range(2000):
        numpy_step()
    numpy_cpu_us = (time.process_time() - t0) / 2000 * 1e6

    peer = (f"numpy step {name}", numpy_step, 1)
    return [
        {"name": f"native step {name} (C loop, CPU time)", "us": cpu_us,
         "peer": f"numpy step {name} (CPU time)", "peer_us": numpy_cpu_us,
         "ratio": numpy_cpu_us / cpu_us},
        {"name": f"native step {name} (C loop)", "fn": c_loop, "n_inner": n_loop,
         "peer": peer},
        {"name": f"native step {name} (ctypes call)", "fn": ctypes_step, "n_inner": 1,
         "peer": peer},
    ]


def cases(workdir: Path | None = None):
    """The benchmark group's cases (``python -m bench`` reads ``cases``)."""
    return native_controller_step_cases(workdir)

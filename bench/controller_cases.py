"""Benchmark cases: one control step of each paper controller (warm, mid-run state)."""

from __future__ import annotations

import math

import numpy as np

from fmu_controller.controllers import make_controller


def _stepper(name: str):
    ctrl = make_controller(name)
    x = np.array([1.2, 0.4, 0.0, 0.0])
    h = 1e-3
    for k in range(200):  # leave the start-up transient
        t = k * h
        ctrl.step(t, x, np.array([math.sin(t), math.cos(t), math.cos(t), -math.sin(t),
                                  -math.sin(t), -math.cos(t)]))
    ref = np.array([0.2, 0.98, 0.98, -0.2, -0.2, -0.98])
    state = {"t": ctrl.t}

    def step():
        state["t"] += h
        ctrl.step(state["t"], x, ref)

    return step


def cases():
    return [(f"controller step {name}", _stepper(name), 1)
            for name in ("IT2-AFSTC", "FSTC", "FSMC")]

"""Test FMU that fails on purpose from time ``t_fail`` on: ``mode`` 0 discards the step
(do_step returns False), 1 makes the output NaN, 2 raises inside do_step (fmi2Fatal),
3 aborts the process (SIGABRT), 4 dereferences NULL (SIGSEGV), 5 calls ``os._exit(7)``,
6 hangs (sleeps for ever)."""

import ctypes
import os
import time

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status


class CosimTestFaulty(Fmi2Slave):
    """Output ``y`` = time while healthy; input ``u`` (unused)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.t_fail = 0.5
        self.mode = 0
        self.register_variable(Real("u", causality=Fmi2Causality.input,
                                    variability=Fmi2Variability.continuous))
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.continuous))
        self.register_variable(Real("t_fail", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Integer("mode", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed))

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        for u in root.iter("Unknown"):
            u.set("dependencies", "")
        return root

    def do_step(self, current_time, step_size):
        if current_time >= self.t_fail - 1e-12:
            if self.mode == 0:
                self.log(f"step from t={current_time:.6g} rejected: tolerance not met",
                         Fmi2Status.discard)
                return False
            if self.mode == 1:
                self.y = float("nan")
                return True
            if self.mode == 3:
                os.abort()
            if self.mode == 4:
                ctypes.string_at(0)
            if self.mode == 5:
                os._exit(7)
            if self.mode == 6:
                while True:
                    time.sleep(1.0)
            raise RuntimeError("deliberate failure inside do_step")
        self.y = current_time + step_size
        return True

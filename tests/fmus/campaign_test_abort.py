"""Test FMU of the campaign tests: a scalar loop that can diverge or abort its process.

Outputs ``y = y0 exp(rate t)`` (the "state"), ``e = 0.1 y`` (the "error") and
``u = sin(50 t)`` (the "control"), exact at every communication point.  With ``abort = true``
``do_step`` calls ``os.abort()`` once the time reaches ``t_abort`` (SIGABRT: the importing
process dies, as with a segfaulting FMU); with ``fatal = true`` it raises there instead
(pythonfmu returns fmi2Fatal: the FMU may not be called again in that process).
"""

import math
import os

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class CampaignTestAbort(Fmi2Slave):
    """See the module docstring."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.y0 = 1.0
        self.rate = -1.0
        self.abort = False
        self.fatal = False
        self.t_abort = 0.1
        self.y = self.y0
        self.e = 0.1 * self.y0
        self.u = 0.0
        for name in ("y", "e", "u"):
            self.register_variable(Real(name, causality=Fmi2Causality.output,
                                        variability=Fmi2Variability.continuous))
        for name in ("y0", "rate", "t_abort"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))
        for name in ("abort", "fatal"):
            self.register_variable(Boolean(name, causality=Fmi2Causality.parameter,
                                           variability=Fmi2Variability.fixed))

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        for u in root.iter("Unknown"):
            u.set("dependencies", "")
        return root

    def exit_initialization_mode(self):
        self.y = self.y0
        self.e = 0.1 * self.y
        self.u = 0.0

    def do_step(self, current_time, step_size):
        if self.abort and current_time >= self.t_abort - 1e-12:
            os.abort()
        if self.fatal and current_time >= self.t_abort - 1e-12:
            raise RuntimeError("deliberate fatal error")
        t = current_time + step_size
        self.y = self.y0 * math.exp(self.rate * t)
        self.e = 0.1 * self.y
        self.u = math.sin(50.0 * t)
        return True

"""Test FMU: stair, an Integer counter that adds ``inc`` at every step whose start time is a
multiple of ``period`` (t = k h, k h / period integral)."""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


class CosimTestStair(Fmi2Slave):
    """Integer output ``counter``, Integer input ``inc``, Real parameter ``period``."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.counter = 0
        self.inc = 1
        self.period = 0.1
        self.register_variable(Integer("counter", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(Integer("inc", causality=Fmi2Causality.input,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(Real("period", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        for u in root.iter("Unknown"):
            u.set("dependencies", "2")
        return root

    def do_step(self, current_time, step_size):
        n = current_time / self.period
        if abs(n - round(n)) < 1e-9:
            self.counter += int(self.inc)
        return True

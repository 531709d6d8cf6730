"""Test FMU: Dahlquist equation x' = -k x, forward Euler over each step (like the FMI
Reference FMU): x_{n+1} = x_n - h k x_n."""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class CosimTestDahlquist(Fmi2Slave):
    """State ``x`` (output, no direct feedthrough), parameters ``k`` and ``x0``."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x = 1.0
        self.k = 1.0
        self.x0 = 1.0
        self.register_variable(Real("x", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.continuous))
        self.register_variable(Real("k", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Real("x0", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        for u in root.iter("Unknown"):
            u.set("dependencies", "")
        return root

    def exit_initialization_mode(self):
        self.x = self.x0

    def do_step(self, current_time, step_size):
        self.x = self.x - step_size * self.k * self.x
        return True

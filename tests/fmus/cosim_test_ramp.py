"""Test FMU: y = t (time at the end of the last step; 0 after initialisation) and t_start
(the communication point the last step started from, exactly as the master passed it)."""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class CosimTestRamp(Fmi2Slave):
    """Source: output ``y`` equals the current time (no inputs)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.y = 0.0
        self.t_start = 0.0
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.continuous))
        self.register_variable(Real("t_start", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.continuous))

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        for u in root.iter("Unknown"):
            u.set("dependencies", "")
        return root

    def do_step(self, current_time, step_size):
        self.y = current_time + step_size
        self.t_start = current_time
        return True

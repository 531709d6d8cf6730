"""Test FMU: a sampled-data block, y_k = gain * u(t_k) computed in doStep (discrete output,
declared without feedthrough, as the project's controllers)."""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class CosimTestSampler(Fmi2Slave):
    """Output ``y`` (discrete, no feedthrough) = ``gain`` * input ``u`` read at the step's start."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.gain = 1.0
        self.register_variable(Real("u", causality=Fmi2Causality.input,
                                    variability=Fmi2Variability.continuous))
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.discrete))
        self.register_variable(Real("gain", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        for u in root.iter("Unknown"):
            u.set("dependencies", "")
        return root

    def do_step(self, current_time, step_size):
        self.y = self.gain * self.u
        return True

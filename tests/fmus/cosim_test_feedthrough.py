"""Test FMU: sampled feedthrough, y = gain * u with u read at the start of the step."""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class CosimTestFeedthrough(Fmi2Slave):
    """Output ``y`` = ``gain`` * input ``u`` (u at the step's start); y depends on u."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.gain = 1.0
        self.register_variable(Real("u", causality=Fmi2Causality.input,
                                    variability=Fmi2Variability.continuous))
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.continuous))
        self.register_variable(Real("gain", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))

    def to_xml(self, model_options=None):
        root = super().to_xml(model_options or {})
        for u in root.iter("Unknown"):
            u.set("dependencies", "1")   # index of u in ModelVariables
            u.set("dependenciesKind", "dependent")
        return root

    def do_step(self, current_time, step_size):
        self.y = self.gain * self.u
        return True

"""A user's own plant, written with pythonfmu: a damped pendulum

    m l^2 theta'' + b theta' + m g l sin(theta) = tau

with the torque ``tau`` held over each communication step and four RK4 sub-steps per step.
Build it with ``pythonfmu build -f examples/my_plant/pendulum.py -d examples/my_plant/build``.

pythonfmu 0.7 writes no units, no output dependencies and no InitialUnknowns; ``to_xml``
below adds them to the model description it generates, so that ``cosim validate`` finds
nothing to warn about: the outputs are states (they depend on no input, ``dependencies=""``)
and their values after initialisation depend on the start parameters only.
"""

import math
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

#: unit name -> SI base-unit exponents (FMI 2.0 <BaseUnit>)
UNITS = {"rad": {"rad": 1}, "rad/s": {"rad": 1, "s": -1}, "N.m": {"kg": 1, "m": 2, "s": -2},
         "N.m.s": {"kg": 1, "m": 2, "s": -1}, "kg": {"kg": 1}, "m": {"m": 1},
         "m/s2": {"m": 1, "s": -2}}
#: variable name -> (causality, start, unit, description)
VARIABLES = {
    "tau": ("input", 0.0, "N.m", "applied torque"),
    "theta": ("output", 0.0, "rad", "angle from the downward vertical"),
    "dtheta": ("output", 0.0, "rad/s", "angular velocity"),
    "m": ("parameter", 1.0, "kg", "mass"),
    "l": ("parameter", 0.5, "m", "length"),
    "b": ("parameter", 0.1, "N.m.s", "viscous damping"),
    "g": ("parameter", 9.81, "m/s2", "gravity"),
    "theta0": ("parameter", 0.0, "rad", "initial angle"),
    "dtheta0": ("parameter", 0.0, "rad/s", "initial angular velocity"),
}
SUBSTEPS = 4


class Pendulum(Fmi2Slave):
    """The damped pendulum; outputs ``theta``, ``dtheta``, input ``tau``."""

    description = "Damped pendulum m l^2 theta'' + b theta' + m g l sin(theta) = tau"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, (causality, start, _, description) in VARIABLES.items():
            setattr(self, name, start)
            kind = {"input": Fmi2Variability.continuous, "output": Fmi2Variability.continuous,
                    "parameter": Fmi2Variability.fixed}[causality]
            self.register_variable(Real(name, causality=getattr(Fmi2Causality, causality),
                                        variability=kind, description=description))

    def enter_initialization_mode(self):
        # the initial state from the start parameters, readable during initialisation
        # (InitialUnknowns: theta depends on theta0, dtheta on dtheta0)
        self.theta, self.dtheta = self.theta0, self.dtheta0

    def exit_initialization_mode(self):
        self.theta, self.dtheta = self.theta0, self.dtheta0  # parameters set in between

    def _f(self, theta, dtheta):
        inertia = self.m * self.l ** 2
        ddtheta = (self.tau - self.b * dtheta
                   - self.m * self.g * self.l * math.sin(theta)) / inertia
        return dtheta, ddtheta

    def do_step(self, current_time, step_size):
        h = step_size / SUBSTEPS
        x, v = self.theta, self.dtheta
        for _ in range(SUBSTEPS):
            k1 = self._f(x, v)
            k2 = self._f(x + h / 2 * k1[0], v + h / 2 * k1[1])
            k3 = self._f(x + h / 2 * k2[0], v + h / 2 * k2[1])
            k4 = self._f(x + h * k3[0], v + h * k3[1])
            x += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            v += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        self.theta, self.dtheta = x, v
        return True

    def to_xml(self, model_options=None):
        """pythonfmu's model description plus units, dependencies and InitialUnknowns."""
        root = super().to_xml(model_options or {})
        index = {}  # variable name -> 1-based index in ModelVariables
        for i, sv in enumerate(root.find("ModelVariables"), start=1):
            index[sv.get("name")] = i
            sv.find("Real").set("unit", VARIABLES[sv.get("name")][2])
        units = Element("UnitDefinitions")
        for name, exponents in UNITS.items():
            SubElement(SubElement(units, "Unit", name=name), "BaseUnit",
                       {k: str(v) for k, v in exponents.items()})
        root.insert(list(root).index(root.find("CoSimulation")) + 1, units)
        structure = root.find("ModelStructure")
        for unknown in structure.find("Outputs"):
            unknown.set("dependencies", "")  # states: no direct feedthrough from tau
        initial = SubElement(structure, "InitialUnknowns")
        starts = {"theta": "theta0", "dtheta": "dtheta0"}
        for name, start in starts.items():
            SubElement(initial, "Unknown", index=str(index[name]),
                       dependencies=str(index[start]))
        return root

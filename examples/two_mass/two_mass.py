"""A user's own plant, written with pythonfmu: two carts coupled by a spring and a damper,
each pushed by its own force, with viscous and (smoothed) Coulomb friction

    m1 x1'' = F1 - b1 x1' - fc1 tanh(x1' / v_s) - k (x1 - x2) - c (x1' - x2')
    m2 x2'' = F2 - b2 x2' - fc2 tanh(x2' / v_s) + k (x1 - x2) + c (x1' - x2')

(n = 2, p = k = 2: outputs ``x[1]``, ``x[2]``, ``dx[1]``, ``dx[2]``, inputs ``F[1]``,
``F[2]``), the forces held over each communication step, four RK4 sub-steps per step.
Build it with ``pythonfmu build -f examples/two_mass/two_mass.py -d examples/two_mass/build``.

As ``examples/my_plant/pendulum.py``, ``to_xml`` adds the units, the outputs' (empty)
dependencies and the InitialUnknowns that pythonfmu 0.7 does not write.
"""

import math
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

#: unit name -> SI base-unit exponents (FMI 2.0 <BaseUnit>)
UNITS = {"m": {"m": 1}, "m/s": {"m": 1, "s": -1}, "N": {"kg": 1, "m": 1, "s": -2},
         "kg": {"kg": 1}, "N/m": {"kg": 1, "s": -2}, "N.s/m": {"kg": 1, "s": -1}}
#: variable name -> (causality, start, unit, description)
VARIABLES = {
    "F[1]": ("input", 0.0, "N", "force on cart 1"),
    "F[2]": ("input", 0.0, "N", "force on cart 2"),
    "x[1]": ("output", 0.0, "m", "position of cart 1"),
    "x[2]": ("output", 0.0, "m", "position of cart 2"),
    "dx[1]": ("output", 0.0, "m/s", "velocity of cart 1"),
    "dx[2]": ("output", 0.0, "m/s", "velocity of cart 2"),
    "m1": ("parameter", 1.0, "kg", "mass of cart 1"),
    "m2": ("parameter", 0.5, "kg", "mass of cart 2"),
    "k": ("parameter", 20.0, "N/m", "coupling spring"),
    "c": ("parameter", 0.5, "N.s/m", "coupling damper"),
    "b1": ("parameter", 0.2, "N.s/m", "viscous friction of cart 1"),
    "b2": ("parameter", 0.2, "N.s/m", "viscous friction of cart 2"),
    "fc1": ("parameter", 0.3, "N", "Coulomb friction of cart 1"),
    "fc2": ("parameter", 0.2, "N", "Coulomb friction of cart 2"),
    "v_s": ("parameter", 0.01, "m/s", "velocity scale of the smoothed Coulomb friction"),
    "x0[1]": ("parameter", 0.0, "m", "initial position of cart 1"),
    "x0[2]": ("parameter", 0.0, "m", "initial position of cart 2"),
}
STATES = ("x[1]", "x[2]", "dx[1]", "dx[2]")
STARTS = {"x[1]": "x0[1]", "x[2]": "x0[2]"}
SUBSTEPS = 4


class TwoMass(Fmi2Slave):
    """Two coupled carts; outputs ``x[i]``, ``dx[i]``, inputs ``F[i]``."""

    description = "Two carts coupled by a spring and a damper, a force on each"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.v = {name: start for name, (_, start, _, _) in VARIABLES.items()}
        for name, (causality, _, _, description) in VARIABLES.items():
            kind = {"input": Fmi2Variability.continuous, "output": Fmi2Variability.continuous,
                    "parameter": Fmi2Variability.fixed}[causality]
            self.register_variable(Real(
                name, causality=getattr(Fmi2Causality, causality), variability=kind,
                description=description, getter=lambda n=name: self.v[n],
                setter=lambda value, n=name: self.v.__setitem__(n, value)))

    def _start(self):
        v = self.v
        v["x[1]"], v["x[2]"], v["dx[1]"], v["dx[2]"] = v["x0[1]"], v["x0[2]"], 0.0, 0.0

    def enter_initialization_mode(self):
        self._start()  # readable during initialisation (InitialUnknowns)

    def exit_initialization_mode(self):
        self._start()  # parameters set in between

    def _f(self, x1, x2, v1, v2):
        p = self.v
        spring = p["k"] * (x1 - x2) + p["c"] * (v1 - v2)
        a1 = (p["F[1]"] - p["b1"] * v1 - p["fc1"] * math.tanh(v1 / p["v_s"]) - spring) / p["m1"]
        a2 = (p["F[2]"] - p["b2"] * v2 - p["fc2"] * math.tanh(v2 / p["v_s"]) + spring) / p["m2"]
        return (v1, v2, a1, a2)

    def do_step(self, current_time, step_size):
        h = step_size / SUBSTEPS
        y = [self.v[n] for n in STATES]
        for _ in range(SUBSTEPS):
            k1 = self._f(*y)
            k2 = self._f(*(yi + h / 2 * ki for yi, ki in zip(y, k1)))
            k3 = self._f(*(yi + h / 2 * ki for yi, ki in zip(y, k2)))
            k4 = self._f(*(yi + h * ki for yi, ki in zip(y, k3)))
            y = [yi + h / 6 * (a + 2 * b + 2 * c + d)
                 for yi, a, b, c, d in zip(y, k1, k2, k3, k4)]
        for n, yi in zip(STATES, y):
            self.v[n] = yi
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
            unknown.set("dependencies", "")  # states: no direct feedthrough from F
        initial = SubElement(structure, "InitialUnknowns")
        for name in STATES:
            deps = str(index[STARTS[name]]) if name in STARTS else ""
            SubElement(initial, "Unknown", index=str(index[name]), dependencies=deps)
        return root

"""Test FMU written as a tool user writes one (plain pythonfmu, no declared dependencies): a
third-order linear plant x''' = b u - a0 x - a1 x' - a2 x'', u held over the step, RK4 with
10 sub-steps per communication step."""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class CosimTestUserPlant(Fmi2Slave):
    """Outputs ``x``, ``dx``, ``ddx``; input ``u``; parameters ``a0``, ``a1``, ``a2``, ``b``,
    ``x0``."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.x = 0.0
        self.dx = 0.0
        self.ddx = 0.0
        self.a0, self.a1, self.a2, self.b, self.x0 = 1.0, 3.0, 3.0, 1.0, 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input,
                                    variability=Fmi2Variability.continuous))
        for name in ("x", "dx", "ddx"):
            self.register_variable(Real(name, causality=Fmi2Causality.output,
                                        variability=Fmi2Variability.continuous))
        for name in ("a0", "a1", "a2", "b", "x0"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))

    def exit_initialization_mode(self):
        self.x = self.x0

    def _f(self, s):
        x, dx, ddx = s
        return (dx, ddx, self.b * self.u - self.a0 * x - self.a1 * dx - self.a2 * ddx)

    def do_step(self, current_time, step_size):
        s = (self.x, self.dx, self.ddx)
        h = step_size / 10
        for _ in range(10):
            k1 = self._f(s)
            k2 = self._f([a + h / 2 * b for a, b in zip(s, k1)])
            k3 = self._f([a + h / 2 * b for a, b in zip(s, k2)])
            k4 = self._f([a + h * b for a, b in zip(s, k3)])
            s = [a + h / 6 * (p + 2 * q + 2 * r + w) for a, p, q, r, w in zip(s, k1, k2, k3, k4)]
        self.x, self.dx, self.ddx = s
        return True

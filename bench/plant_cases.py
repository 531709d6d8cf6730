"""Benchmark cases of the two-link arm plant, imported by the bench runner.

``cases()`` returns ``(name, callable, n_inner)`` tuples: the runner times ``callable()`` and
divides by ``n_inner`` (the number of the named operations one call performs).
"""

from __future__ import annotations

from collections.abc import Callable

__all__ = ["cases"]


def cases() -> list[tuple[str, Callable[[], object], int]]:
    """Plant benchmark cases: one rhs evaluation; a 1 ms advance with DP5 and with RK4 1e-4."""
    from fmu_plant.arm import ArmParams, ArmSimulator, _rhs, arm_rhs

    params = ArmParams(coriolis="paper")
    k = params._k
    n_rhs = 1000

    def rhs_inner() -> None:
        for _ in range(n_rhs):
            _rhs(0.3, 1.2, 0.4, 0.1, -0.2, 1.0, 2.0, k)

    x = [1.2, 0.4, 0.1, -0.2]
    u = [1.0, 2.0]

    def rhs_public() -> object:
        return arm_rhs(0.3, x, u, params)

    n_adv = 100

    def advancer(integrator: str, substep: float):
        sim = ArmSimulator(params, x0=(1.2, 0.4, 0.0, 0.0), substep=substep,
                           integrator=integrator)
        state0 = sim.get_state()

        def advance_1ms() -> None:
            sim.set_state(state0)
            for i in range(n_adv):
                sim.advance(i * 1e-3, 1e-3, u)

        return advance_1ms

    return [
        ("plant.rhs (scalar core, per evaluation)", rhs_inner, n_rhs),
        ("plant.arm_rhs (public, validated)", rhs_public, 1),
        ("plant.advance 1 ms, DP5 one step (the default)", advancer("dp5", 1e-3), n_adv),
        ("plant.advance 1 ms, RK4 @ 1e-4 (10 steps)", advancer("rk4", 1e-4), n_adv),
    ]

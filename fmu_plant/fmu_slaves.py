"""FMI 2.0 co-simulation slaves of the plant side: the two-link arm and the reference generator.

Thin adapters over :class:`fmu_plant.arm.ArmSimulator` and
:class:`fmu_plant.reference.SinusoidReference`; all FMI concerns live in
:mod:`fmu_export.pythonfmu_adapter`. Variable names: see the README section
"FMU variables".

Timing (DESIGN.md "Discretisation and timing"): ``TwoLinkArm.do_step(t, h)`` integrates the arm
over ``[t, t + h]`` with the torque input held and publishes ``x(t + h)``;
``Reference.do_step(t, h)`` publishes ``x_d(t + h)``. Before the first step both publish their
values at the start time (the arm its start state, the reference ``x_d(t0)``), computed from the
parameters whenever the host reads them.
"""

from __future__ import annotations

import json
import math
from typing import Any, ClassVar

if __package__ and "." in __package__:  # bundled inside an FMU as <unique>.fmu_plant
    from ..fmu_export.pythonfmu_adapter import FmiAdapter, FmuFailure, Var, check_finite
else:  # pragma: no cover - used when the project is installed
    from fmu_export.pythonfmu_adapter import FmiAdapter, FmuFailure, Var, check_finite

from .arm import INTEGRATORS, ArmParams, ArmSimulator
from .reference import SignalReference, SinusoidReference
from .sensor import Sensor as _SensorModelClass
from .sensor import SensorParams

__all__ = ["GenericReference", "Reference", "Sensor", "TwoLinkArm", "reference_names",
           "MIN_SUBSTEP", "MAX_SUBSTEP", "MAX_SUBSTEPS"]

#: Bounds of the arm's ``substep`` parameter (s) and of the internal steps per doStep: a
#: smaller substep or a longer communication step would make one doStep practically unbounded.
MIN_SUBSTEP = 1e-7
MAX_SUBSTEP = 1.0
MAX_SUBSTEPS = 100_000

_X_NAMES = ("q[1]", "q[2]", "dq[1]", "dq[2]")
_X0_NAMES = ("q0[1]", "q0[2]", "dq0[1]", "dq0[2]")


class TwoLinkArm(FmiAdapter):
    """Two-link arm of the paper (eqs 30-32) with mass variation and disturbance, fixed-step
    DP5 (default) or RK4 sub-steps."""

    fmu_description = (
        "Two-link robot arm (point masses, absolute angles from the upward vertical) of the "
        "IT2-AFSTC paper, eqs 30-32, with mass variation and disturbance torque; fixed-step "
        "Dormand-Prince 5 (default, parameter integrator) or RK4 with internal sub-steps over "
        "each communication step"
    )

    def _variables(self) -> list[Var]:
        p = ArmParams()
        x0 = (1.2, 0.4, 0.0, 0.0)
        init = {n: [n0] for n, n0 in zip(_X_NAMES, _X0_NAMES)}
        out = [
            Var("u[1]", "Real", "input", 0.0, unit="N.m", description="joint 1 torque"),
            Var("u[2]", "Real", "input", 0.0, unit="N.m", description="joint 2 torque"),
        ]
        for name, unit, desc in (
            ("q[1]", "rad", "joint 1 angle from the upward vertical"),
            ("q[2]", "rad", "joint 2 angle from the upward vertical (absolute)"),
            ("dq[1]", "rad/s", "joint 1 angular velocity"),
            ("dq[2]", "rad/s", "joint 2 angular velocity"),
        ):
            out.append(Var(name, "Real", "output", initial="calculated", unit=unit,
                           description=desc, init_depends=init[name]))
        out += [
            Var("m1", "Real", "parameter", p.m1, unit="kg", min=0.0,
                description="nominal mass at the end of link 1 (> 0)"),
            Var("m2", "Real", "parameter", p.m2, unit="kg", min=0.0,
                description="nominal mass at the end of link 2 (> 0)"),
            Var("l1", "Real", "parameter", p.l1, unit="m", min=0.0, description="link 1 length"),
            Var("l2", "Real", "parameter", p.l2, unit="m", min=0.0, description="link 2 length"),
            Var("g", "Real", "parameter", p.g, unit="m/s2", description="gravity acceleration"),
            Var("mass_variation", "Boolean", "parameter", p.mass_variation,
                description="m_i(t) = m_i + dm_i sin(mass_freq t) (paper section 5.2)"),
            Var("dm1", "Real", "parameter", p.dm1, unit="kg",
                description="mass variation amplitude of m1 (|dm1| < m1)"),
            Var("dm2", "Real", "parameter", p.dm2, unit="kg",
                description="mass variation amplitude of m2 (|dm2| < m2)"),
            Var("mass_freq", "Real", "parameter", p.mass_freq, unit="rad/s",
                description="angular frequency of the mass variation"),
            Var("disturbance", "Boolean", "parameter", p.disturbance,
                description="add d_i = d_amp_i sin(d_freq t) + d_vel_i sin(dq_i) + d_pos_i q_i"),
            Var("d_amp[1]", "Real", "parameter", p.d_amp[0], unit="N.m",
                description="disturbance amplitude, joint 1"),
            Var("d_amp[2]", "Real", "parameter", p.d_amp[1], unit="N.m",
                description="disturbance amplitude, joint 2"),
            Var("d_freq", "Real", "parameter", p.d_freq, unit="rad/s",
                description="disturbance angular frequency"),
            Var("d_vel[1]", "Real", "parameter", p.d_vel[0], unit="N.m",
                description="disturbance coefficient of sin(dq1)"),
            Var("d_vel[2]", "Real", "parameter", p.d_vel[1], unit="N.m",
                description="disturbance coefficient of sin(dq2)"),
            Var("d_pos[1]", "Real", "parameter", p.d_pos[0], unit="N.m/rad",
                description="disturbance coefficient of q1 (N.m/rad)"),
            Var("d_pos[2]", "Real", "parameter", p.d_pos[1], unit="N.m/rad",
                description="disturbance coefficient of q2 (N.m/rad)"),
            Var("coriolis_paper", "Boolean", "parameter", p.coriolis == "paper",
                description="true: Coriolis matrix as printed in the paper; "
                            "false: the Lagrangian (energy-conserving) one"),
            Var("integrator", "String", "parameter", "dp5",
                description="internal integrator: dp5 (Dormand-Prince 5th order, default) or "
                            "rk4 (classical Runge-Kutta)"),
            Var("substep", "Real", "parameter", 1e-3, unit="s", min=MIN_SUBSTEP, max=MAX_SUBSTEP,
                description="largest internal step (1e-7 .. 1 s); 1e-3 suits dp5, DESIGN.md's RK4 "
                            "setting is rk4 with 1e-4"),
        ]
        for name, value, unit in zip(_X0_NAMES, x0, ("rad", "rad", "rad/s", "rad/s")):
            out.append(Var(name, "Real", "parameter", value, unit=unit,
                           description=f"initial value of {name[:-4]}{name[-3:]}"))
        return out

    def __init__(self, **kwargs: Any) -> None:
        self.sim: ArmSimulator | None = None
        super().__init__(**kwargs)
        self._initial_outputs()

    def _initial_outputs(self) -> None:
        v = self.v
        for n, n0 in zip(_X_NAMES, _X0_NAMES):
            v[n] = v[n0]

    def _params(self) -> ArmParams:
        v = self.v
        try:
            return ArmParams(
                m1=v["m1"], m2=v["m2"], l1=v["l1"], l2=v["l2"], g=v["g"],
                mass_variation=v["mass_variation"], dm1=v["dm1"], dm2=v["dm2"],
                mass_freq=v["mass_freq"], disturbance=v["disturbance"],
                d_amp=(v["d_amp[1]"], v["d_amp[2]"]), d_freq=v["d_freq"],
                d_vel=(v["d_vel[1]"], v["d_vel[2]"]), d_pos=(v["d_pos[1]"], v["d_pos[2]"]),
                coriolis="paper" if v["coriolis_paper"] else "lagrange",
            )
        except ValueError as exc:
            raise FmuFailure(f"parameter out of range: {exc}") from exc

    def _make_sim(self) -> ArmSimulator:
        v = self.v
        for n in _X0_NAMES:
            check_finite(f"parameter {n}", v[n])
        sub = v["substep"]
        if not (math.isfinite(sub) and MIN_SUBSTEP <= sub <= MAX_SUBSTEP):
            raise FmuFailure(f"parameter substep = {sub!r} is out of range: must be in "
                             f"[{MIN_SUBSTEP:g}, {MAX_SUBSTEP:g}] s")
        integrator = v["integrator"]
        if integrator not in INTEGRATORS:
            raise FmuFailure(f"parameter integrator = {integrator!r} is out of range: must be "
                             f"one of {sorted(INTEGRATORS)}")
        return ArmSimulator(self._params(), x0=[v[n] for n in _X0_NAMES], substep=sub,
                            t0=self.start_time, integrator=integrator)

    def _initialize(self) -> None:
        self.sim = self._make_sim()
        self._initial_outputs()

    def _step(self, t: float, h: float) -> None:
        v = self.v
        u1 = v["u[1]"]
        u2 = v["u[2]"]
        if not math.isfinite(u1):
            raise FmuFailure(f"input u[1] = {u1!r} is not finite")
        if not math.isfinite(u2):
            raise FmuFailure(f"input u[2] = {u2!r} is not finite")
        sub = self.sim.substep
        n_sub = math.ceil(h / sub - 1e-9)
        if n_sub > MAX_SUBSTEPS:
            raise FmuFailure(f"step h = {h!r} with substep = {sub!r} needs "
                             f"{n_sub} internal steps; at most {MAX_SUBSTEPS} are allowed")
        x = self.sim.advance_values(*self.grid_interval(t, h), (u1, u2))
        for i, n in enumerate(_X_NAMES):
            if not math.isfinite(x[i]):
                raise FmuFailure(f"the arm state diverged: {n} = {x[i]!r} at t = {t + h!r}")
            v[n] = x[i]

    def _model_state(self) -> Any:
        return None if self.sim is None else self.sim.get_state()

    def _restore_model_state(self, state: Any) -> None:
        if state is None:
            self.sim = None
            return
        self.sim = self._make_sim()
        self.sim.set_state(state)


_REF_OUT = (
    ("q_ref", "rad", "reference angle"),
    ("dq_ref", "rad/s", "reference angular velocity"),
    ("ddq_ref", "rad/s2", "reference angular acceleration"),
)


class Reference(FmiAdapter):
    """Sinusoidal joint reference q_d,i = offset_i + amplitude_i sin(omega_i t + phase_i)."""

    fmu_description = (
        "Sinusoidal reference trajectory and its first two derivatives per joint, "
        "q_d,i = offset_i + amplitude_i sin(omega_i t + phase_i); paper: q_d = [sin t, cos t]"
    )
    p = 2

    def _variables(self) -> list[Var]:
        ref = SinusoidReference()
        p = self.p
        params = []
        for attr, unit, desc in (
            ("amplitude", "rad", "amplitude"),
            ("omega", "rad/s", "angular frequency"),
            ("phase", "rad", "phase"),
            ("offset", "rad", "offset"),
        ):
            for i in range(p):
                params.append(Var(f"{attr}[{i + 1}]", "Real", "parameter",
                                  getattr(ref, attr)[i], unit=unit,
                                  description=f"reference {desc}, joint {i + 1}"))
        outs = []
        for base, unit, desc in _REF_OUT:
            for i in range(p):
                deps = [f"{a}[{i + 1}]" for a in ("amplitude", "omega", "phase", "offset")]
                outs.append(Var(f"{base}[{i + 1}]", "Real", "output", initial="calculated",
                                unit=unit, description=f"{desc}, joint {i + 1}",
                                init_depends=deps))
        return outs + params

    def __init__(self, **kwargs: Any) -> None:
        self.ref: SinusoidReference | None = None
        super().__init__(**kwargs)
        self._initial_outputs()

    def _make_ref(self) -> SinusoidReference:
        v = self.v
        p = self.p
        vals = {}
        for attr in ("amplitude", "omega", "phase", "offset"):
            vals[attr] = [check_finite(f"parameter {attr}[{i + 1}]", v[f"{attr}[{i + 1}]"])
                          for i in range(p)]
        return SinusoidReference(**vals)

    def _publish(self, t: float) -> None:
        r = self.ref.evaluate(t).tolist()
        v = self.v
        p = self.p
        names = [f"{base}[{i + 1}]" for base, _, _ in _REF_OUT for i in range(p)]
        for n, x in zip(names, r):  # finite parameters can still overflow (1e308 * 1e308)
            if not math.isfinite(x):
                raise FmuFailure(f"output {n} = {x!r} at t = {t!r} is not finite (amplitude "
                                 "and omega too large)")
        for n, x in zip(names, r):
            v[n] = x

    def _initial_outputs(self) -> None:
        self.ref = self._make_ref()
        self._publish(self.start_time)

    def _initialize(self) -> None:
        self._initial_outputs()

    def _step(self, t: float, h: float) -> None:
        self._publish(self._end_time(t, h))

    def _end_time(self, t: float, h: float) -> float:
        """End of the step ``[t, t + h]`` as the master computes its next point.

        On the grid (:meth:`grid_time`) that is ``t0 + (k + 1) h``, which can differ from the
        floating-point ``t + h`` by one ulp; publishing x_d at the master's own ``t_(k+1)``
        keeps the FMU loop bit-identical to the in-process loop. Off the grid (variable steps):
        ``t + h``.
        """
        return self.grid_time(t + h, h)

    def _restore_model_state(self, state: Any) -> None:
        # The reference has no internal state: rebuild it from the restored parameters.
        try:
            self.ref = self._make_ref()
        except FmuFailure:
            self.ref = None


_SIGNAL_PARAMS = (("amplitude", "sines", "amplitude of sinusoid"),
                  ("omega", "sines", "angular frequency (rad/s) of sinusoid"),
                  ("phase", "sines", "phase (rad) of sinusoid"),
                  ("step_height", "steps", "height of smoothed step"),
                  ("step_time", "steps", "time (s) of smoothed step"),
                  ("step_rise", "steps", "rise time constant tau (s, > 0) of smoothed step"))


def reference_names(config: dict[str, Any]) -> tuple[list[str], list[str | None], int, int]:
    """FMI names and units of a generic controller's reference inputs, from its parsed TOML:
    ``[fmu.variables] reference`` or the defaults ``x_ref[i]``, ``dx_ref[i]``, ...,
    ``d...dx_ref[i]`` (one ``d`` per derivative order, as the controller names them); and
    ``(p, n)``."""
    ctrl = dict(config.get("controller", {}))
    n, p = int(ctrl.get("n", 2)), int(ctrl.get("p", 2))
    var = dict(config.get("fmu", {}).get("variables", {}))
    names = list(var.get("reference") or ["d" * o + f"x_ref[{i + 1}]" for o in range(n + 1)
                                          for i in range(p)])
    units = list(var.get("reference_units") or [None] * len(names))
    if len(names) != (n + 1) * p or len(units) != len(names):
        raise ValueError(f"[fmu.variables] reference needs (n+1)*p = {(n + 1) * p} names "
                         f"(and as many units), got {len(names)}")
    return names, units, p, n


class GenericReference(FmiAdapter):
    """Reference of p channels and derivatives up to n matching a TOML controller (the
    ``fmu_config`` JSON set by the build): sinusoids with an offset, sums of them and smoothed
    steps (:class:`fmu_plant.reference.SignalReference`), values from the TOML's
    ``[reference]`` table as parameter start values. ``doStep(t, h)`` publishes x_d(t + h)."""

    fmu_config: ClassVar[str | None] = None
    fmu_description = ("Reference trajectory x_d and its derivatives up to the system order "
                       "(sinusoids with offset, sums of them, smoothed steps)")

    def _config(self) -> tuple[dict[str, Any], SignalReference]:
        cfg = json.loads(self.fmu_config or "{}")
        names, units, p, n = reference_names(cfg)
        ref = dict(cfg.get("reference", {}))
        unknown = sorted(set(ref) - {"offset"} - {a for a, _, _ in _SIGNAL_PARAMS})
        if unknown:
            raise ValueError(f"[reference]: unknown key(s) {unknown}")
        return cfg, SignalReference(p, n, **ref)

    def _variables(self) -> list[Var]:
        _, sig = self._config()
        names, units, p, n = reference_names(json.loads(self.fmu_config or "{}"))
        base_unit = units[0] if units else None
        outs = []
        for idx, name in enumerate(names):
            order, ch = divmod(idx, p)
            outs.append(Var(name, "Real", "output", initial="calculated", unit=units[idx],
                            description=f"reference x_d^({order}), channel {ch + 1}"))
        params = [Var(f"offset[{i + 1}]", "Real", "parameter", sig.offset[i], unit=base_unit,
                      description=f"offset of channel {i + 1}") for i in range(p)]
        counts = {"sines": sig.sines, "steps": sig.steps}
        for attr, count, desc in _SIGNAL_PARAMS:
            for i in range(p):
                for m in range(counts[count]):
                    params.append(Var(f"{attr}[{i + 1},{m + 1}]", "Real", "parameter",
                                      getattr(sig, attr)[i][m],
                                      description=f"{desc} {m + 1}, channel {i + 1}"))
        return outs + params

    def __init__(self, **kwargs: Any) -> None:
        self.sig: SignalReference | None = None
        cfg, sig = self._config()
        self._p, self._n, self._shape = sig.p, sig.n, (sig.sines, sig.steps)
        self._ref_names = reference_names(cfg)[0]
        super().__init__(**kwargs)
        self._safe_initial_outputs()

    def _make(self) -> SignalReference:
        v, p = self.v, self._p
        ns, nq = self._shape

        def tab(attr: str, cols: int) -> list[list[float]]:
            return [[check_finite(f"parameter {attr}[{i + 1},{m + 1}]",
                                  v[f"{attr}[{i + 1},{m + 1}]"]) for m in range(cols)]
                    for i in range(p)]

        try:
            return SignalReference(
                p, self._n,
                offset=[check_finite(f"parameter offset[{i + 1}]", v[f"offset[{i + 1}]"])
                        for i in range(p)],
                amplitude=tab("amplitude", ns), omega=tab("omega", ns), phase=tab("phase", ns),
                step_height=tab("step_height", nq), step_time=tab("step_time", nq),
                step_rise=tab("step_rise", nq))
        except ValueError as exc:
            raise FmuFailure(f"parameters rejected: {exc}") from exc

    def _publish(self, t: float) -> None:
        for name, x in zip(self._ref_names, self.sig.values(t)):
            self.v[name] = x

    def _initial_outputs(self) -> None:
        self.sig = self._make()
        self._publish(self.start_time)

    def _initialize(self) -> None:
        self._initial_outputs()

    def _step(self, t: float, h: float) -> None:
        self._publish(self.grid_time(t + h, h))

    def _restore_model_state(self, state: Any) -> None:
        try:
            self.sig = self._make()
        except FmuFailure:
            self.sig = None


_MEAS_NAMES = ("q_meas[1]", "q_meas[2]", "dq_meas[1]", "dq_meas[2]")
_NOISE_NAMES = ("noise_q[1]", "noise_q[2]", "noise_dq[1]", "noise_dq[2]")
_QUANT_NAMES = ("quantum_q[1]", "quantum_q[2]", "quantum_dq[1]", "quantum_dq[2]")
_UNITS = ("rad", "rad", "rad/s", "rad/s")


class Sensor(FmiAdapter):
    """Measurement of the arm's state: Gaussian noise, quantisation, delay (beyond the paper).

    Placed between the arm and the controller: inputs ``q[i]``, ``dq[i]`` (connect the arm's
    outputs), outputs ``q_meas[i]``, ``dq_meas[i]`` (connect the controller's inputs). At
    exitInitializationMode the sensor measures its inputs as the host set them (``x(t0)``); each
    ``do_step`` measures its inputs again and publishes the result. Step it after the arm and
    before the controller (Gauss-Seidel order arm, sensor, controller, or the master's
    controller, arm, sensor, reference): its inputs are then ``x(t_(k+1))`` and the controller
    reads at ``t_k`` the measurement of ``x(t_k)``, as the in-process loop with a
    :class:`fmu_plant.sensor.Sensor` does (the same samples, bit for bit). Under a Jacobi master
    the sensor adds one sample of delay.
    """

    fmu_description = (
        "Sensor of the two-link arm (beyond the paper): Gaussian noise seeded per channel, "
        "quantisation and a delay of whole samples on q and dq, between the arm and the "
        "controller"
    )

    def _variables(self) -> list[Var]:
        out = []
        for name, unit in zip(_X_NAMES, _UNITS):
            out.append(Var(name, "Real", "input", 0.0, unit=unit,
                           description=f"true {name} (from the arm)"))
        for name, src, unit in zip(_MEAS_NAMES, _X_NAMES, _UNITS):
            out.append(Var(name, "Real", "output", 0.0, variability="discrete", unit=unit,
                           description=f"measured {src}: noise, quantisation, delay"))
        for name, unit in zip(_NOISE_NAMES, _UNITS):
            out.append(Var(name, "Real", "parameter", 0.0, unit=unit, min=0.0,
                           description="standard deviation of the Gaussian noise (>= 0)"))
        for name, unit in zip(_QUANT_NAMES, _UNITS):
            out.append(Var(name, "Real", "parameter", 0.0, unit=unit, min=0.0,
                           description="quantisation step (>= 0, 0 = off)"))
        out.append(Var("delay", "Integer", "parameter", 0, min=0, max=10_000,
                       description="delay in whole samples (communication steps), 0..10000"))
        out.append(Var("seed", "Integer", "parameter", 0, min=0,
                       description="seed of the noise (>= 0); channel c uses "
                                   "SeedSequence([seed, c])"))
        return out

    def __init__(self, **kwargs: Any) -> None:
        self.sensor: _SensorModelClass | None = None
        super().__init__(**kwargs)

    def _params(self) -> SensorParams:
        v = self.v
        try:
            return SensorParams(noise_std=tuple(v[n] for n in _NOISE_NAMES),
                                quantum=tuple(v[n] for n in _QUANT_NAMES),
                                delay=int(v["delay"]), seed=int(v["seed"]))
        except (ValueError, TypeError) as exc:
            raise FmuFailure(f"parameter out of range: {exc}") from exc

    def _measure(self) -> None:
        v = self.v
        x = [v[n] for n in _X_NAMES]
        for n, xv in zip(_X_NAMES, x):
            if not math.isfinite(xv):
                raise FmuFailure(f"input {n} = {xv!r} is not finite")
        for n, y in zip(_MEAS_NAMES, self.sensor.measure(x)):
            v[n] = y

    def _initialize(self) -> None:
        self.sensor = _SensorModel(self._params())
        self._measure()

    def _step(self, t: float, h: float) -> None:
        self._measure()

    def _model_state(self) -> Any:
        return None if self.sensor is None else self.sensor.get_state()

    def _restore_model_state(self, state: Any) -> None:
        if state is None:
            self.sensor = None
            return
        self.sensor = _SensorModel(self._params())
        try:
            self.sensor.set_state(state)
        except ValueError as exc:
            raise FmuFailure(f"sensor state rejected: {exc}") from exc


_SensorModel = _SensorModelClass

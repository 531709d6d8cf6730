"""The model side of the plant-side FMUs: initialize, step and state over plain values (no FMI).

One stepper per FMU of :mod:`fmu_plant.declaration` over the values of its declared variables
(name -> value); the FMI side (``fmu_export.fmu_slaves``) owns the values, the FMI state
machine and the time grid, and hands the stepper a ``host`` with ``start_time``,
``grid_time(t, h)`` and ``grid_interval(t, h)`` (the host's times snapped to its step grid). A
bad value raises ValueError naming the variable and its range.

Timing (DESIGN.md "Discretisation and timing"): the arm's ``step(v, t, h)`` integrates over
``[t, t + h]`` with the torque input held and writes ``x(t + h)``; the references write
``x_d(t + h)``; before the first step the arm publishes its start state and the references
``x_d(t0)`` (:meth:`initial_outputs`, whenever a parameter changes).
"""

from __future__ import annotations

import math
from typing import Any

from .arm import INTEGRATORS, ArmParams, ArmSimulator
from .declaration import (
    MAX_SUBSTEP,
    MAX_SUBSTEPS,
    MEAS_NAMES,
    MIN_SUBSTEP,
    NOISE_NAMES,
    QUANT_NAMES,
    REF_OUT,
    X0_NAMES,
    X_NAMES,
    reference_names,
    signal_reference,
)
from .reference import SignalReference, SinusoidReference
from .sensor import Sensor, SensorParams

__all__ = ["ArmStepper", "GenericReferenceStepper", "ReferenceStepper", "SensorStepper",
           "make_stepper"]


def _finite(name: str, x: float) -> float:
    if not math.isfinite(x):
        raise ValueError(f"{name} = {x!r} is not finite")
    return x


class ArmStepper:
    """TwoLinkArm: the arm of eqs 30-32, fixed-step DP5 (default) or RK4 sub-steps."""

    def __init__(self) -> None:
        self.sim: ArmSimulator | None = None

    @staticmethod
    def _params(v: dict[str, Any]) -> ArmParams:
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
            raise ValueError(f"parameter out of range: {exc}") from exc

    def _make_sim(self, v: dict[str, Any], t0: float) -> ArmSimulator:
        for n in X0_NAMES:
            _finite(f"parameter {n}", v[n])
        sub = v["substep"]
        if not (math.isfinite(sub) and MIN_SUBSTEP <= sub <= MAX_SUBSTEP):
            raise ValueError(f"parameter substep = {sub!r} is out of range: must be in "
                             f"[{MIN_SUBSTEP:g}, {MAX_SUBSTEP:g}] s")
        integrator = v["integrator"]
        if integrator not in INTEGRATORS:
            raise ValueError(f"parameter integrator = {integrator!r} is out of range: must be "
                             f"one of {sorted(INTEGRATORS)}")
        return ArmSimulator(self._params(v), x0=[v[n] for n in X0_NAMES], substep=sub,
                            t0=t0, integrator=integrator)

    def initial_outputs(self, v: dict[str, Any], host: Any) -> None:
        """Publish the start state ``x(t0)`` (the parameters ``q0[i]``, ``dq0[i]``)."""
        for n, n0 in zip(X_NAMES, X0_NAMES):
            v[n] = v[n0]

    def initialize(self, v: dict[str, Any], host: Any) -> None:
        """Build the simulator from the parameter values (ValueError on a bad one)."""
        self.sim = self._make_sim(v, host.start_time)
        self.initial_outputs(v, host)

    def step(self, v: dict[str, Any], t: float, h: float, host: Any) -> None:
        """Integrate over ``[t, t + h]`` with ``u`` held; write ``x(t + h)``."""
        u1 = v["u[1]"]
        u2 = v["u[2]"]
        if not math.isfinite(u1):
            raise ValueError(f"input u[1] = {u1!r} is not finite")
        if not math.isfinite(u2):
            raise ValueError(f"input u[2] = {u2!r} is not finite")
        sub = self.sim.substep
        n_sub = math.ceil(h / sub - 1e-9)
        if n_sub > MAX_SUBSTEPS:
            raise ValueError(f"step h = {h!r} with substep = {sub!r} needs "
                             f"{n_sub} internal steps; at most {MAX_SUBSTEPS} are allowed")
        x = self.sim.advance_values(*host.grid_interval(t, h), (u1, u2))
        for i, n in enumerate(X_NAMES):
            if not math.isfinite(x[i]):
                raise ValueError(f"the arm state diverged: {n} = {x[i]!r} at t = {t + h!r}")
            v[n] = x[i]

    def get_state(self) -> Any:
        """JSON-safe state of the simulator (None before initialization)."""
        return None if self.sim is None else self.sim.get_state()

    def set_state(self, state: Any, v: dict[str, Any], host: Any) -> None:
        """Inverse of :meth:`get_state`."""
        if state is None:
            self.sim = None
            return
        self.sim = self._make_sim(v, host.start_time)
        self.sim.set_state(state)


class ReferenceStepper:
    """Reference: q_d,i = offset_i + amplitude_i sin(omega_i t + phase_i), 2 joints."""

    p = 2

    def __init__(self) -> None:
        self.ref: SinusoidReference | None = None
        self._names = [f"{base}[{i + 1}]" for base, _, _ in REF_OUT for i in range(self.p)]

    def _make(self, v: dict[str, Any]) -> SinusoidReference:
        vals = {}
        for attr in ("amplitude", "omega", "phase", "offset"):
            vals[attr] = [_finite(f"parameter {attr}[{i + 1}]", v[f"{attr}[{i + 1}]"])
                          for i in range(self.p)]
        return SinusoidReference(**vals)

    def _publish(self, v: dict[str, Any], t: float) -> None:
        r = self.ref.evaluate(t).tolist()
        for n, x in zip(self._names, r):  # finite parameters can still overflow
            if not math.isfinite(x):
                raise ValueError(f"output {n} = {x!r} at t = {t!r} is not finite (amplitude "
                                 "and omega too large)")
        for n, x in zip(self._names, r):
            v[n] = x

    def initial_outputs(self, v: dict[str, Any], host: Any) -> None:
        """Publish ``x_d(t0)``."""
        self.ref = self._make(v)
        self._publish(v, host.start_time)

    def initialize(self, v: dict[str, Any], host: Any) -> None:
        """As :meth:`initial_outputs` (ValueError on a bad parameter)."""
        self.initial_outputs(v, host)

    def step(self, v: dict[str, Any], t: float, h: float, host: Any) -> None:
        """Publish ``x_d`` at the end of the step as the master computes it: on the grid
        ``t0 + (k + 1) h`` (which can differ from ``t + h`` by an ulp), else ``t + h``."""
        self._publish(v, host.grid_time(t + h, h))

    def get_state(self) -> Any:
        """No internal state: the reference is rebuilt from the parameters."""
        return None

    def set_state(self, state: Any, v: dict[str, Any], host: Any) -> None:
        """Rebuild from the restored parameters."""
        try:
            self.ref = self._make(v)
        except ValueError:
            self.ref = None


class GenericReferenceStepper:
    """The reference of a TOML controller: p channels, derivatives up to n (SignalReference)."""

    def __init__(self, config: dict[str, Any]) -> None:
        sig = signal_reference(config)
        self._p, self._n, self._shape = sig.p, sig.n, (sig.sines, sig.steps)
        self._ref_names = reference_names(config)[0]
        self.sig: SignalReference | None = None

    def _make(self, v: dict[str, Any]) -> SignalReference:
        p = self._p
        ns, nq = self._shape

        def tab(attr: str, cols: int) -> list[list[float]]:
            return [[_finite(f"parameter {attr}[{i + 1},{m + 1}]",
                             v[f"{attr}[{i + 1},{m + 1}]"]) for m in range(cols)]
                    for i in range(p)]

        try:
            return SignalReference(
                p, self._n,
                offset=[_finite(f"parameter offset[{i + 1}]", v[f"offset[{i + 1}]"])
                        for i in range(p)],
                amplitude=tab("amplitude", ns), omega=tab("omega", ns), phase=tab("phase", ns),
                step_height=tab("step_height", nq), step_time=tab("step_time", nq),
                step_rise=tab("step_rise", nq))
        except ValueError as exc:
            raise ValueError(f"parameters rejected: {exc}") from exc

    def _publish(self, v: dict[str, Any], t: float) -> None:
        for name, x in zip(self._ref_names, self.sig.values(t)):
            v[name] = x

    def initial_outputs(self, v: dict[str, Any], host: Any) -> None:
        """Publish ``x_d(t0)``."""
        self.sig = self._make(v)
        self._publish(v, host.start_time)

    def initialize(self, v: dict[str, Any], host: Any) -> None:
        """As :meth:`initial_outputs`."""
        self.initial_outputs(v, host)

    def step(self, v: dict[str, Any], t: float, h: float, host: Any) -> None:
        """Publish ``x_d`` at the end of the step (on the grid)."""
        self._publish(v, host.grid_time(t + h, h))

    def get_state(self) -> Any:
        """No internal state."""
        return None

    def set_state(self, state: Any, v: dict[str, Any], host: Any) -> None:
        """Rebuild from the restored parameters."""
        try:
            self.sig = self._make(v)
        except ValueError:
            self.sig = None


class SensorStepper:
    """Sensor: Gaussian noise, quantisation, delay on q and dq (beyond the paper).

    At initialization the sensor measures its inputs as the host set them (``x(t0)``); each
    step measures its inputs again (step it after the arm, before the controller)."""

    def __init__(self) -> None:
        self.sensor: Sensor | None = None

    @staticmethod
    def _params(v: dict[str, Any]) -> SensorParams:
        try:
            return SensorParams(noise_std=tuple(v[n] for n in NOISE_NAMES),
                                quantum=tuple(v[n] for n in QUANT_NAMES),
                                delay=int(v["delay"]), seed=int(v["seed"]))
        except (ValueError, TypeError) as exc:
            raise ValueError(f"parameter out of range: {exc}") from exc

    def _measure(self, v: dict[str, Any]) -> None:
        x = [v[n] for n in X_NAMES]
        for n, xv in zip(X_NAMES, x):
            if not math.isfinite(xv):
                raise ValueError(f"input {n} = {xv!r} is not finite")
        for n, y in zip(MEAS_NAMES, self.sensor.measure(x)):
            v[n] = y

    def initial_outputs(self, v: dict[str, Any], host: Any) -> None:
        """The outputs before initialization are their start values."""

    def initialize(self, v: dict[str, Any], host: Any) -> None:
        """Build the sensor and measure ``x(t0)``."""
        self.sensor = Sensor(self._params(v))
        self._measure(v)

    def step(self, v: dict[str, Any], t: float, h: float, host: Any) -> None:
        """Measure the inputs."""
        self._measure(v)

    def get_state(self) -> Any:
        """JSON-safe state (None before initialization)."""
        return None if self.sensor is None else self.sensor.get_state()

    def set_state(self, state: Any, v: dict[str, Any], host: Any) -> None:
        """Inverse of :meth:`get_state`."""
        if state is None:
            self.sensor = None
            return
        self.sensor = Sensor(self._params(v))
        try:
            self.sensor.set_state(state)
        except ValueError as exc:
            raise ValueError(f"sensor state rejected: {exc}") from exc


def make_stepper(model: str, config: dict[str, Any] | None = None):
    """The stepper of the plant-side FMU ``model`` (see :func:`declaration.declare`)."""
    if model == "TwoLinkArm":
        return ArmStepper()
    if model == "Reference":
        return ReferenceStepper()
    if model == "Sensor":
        return SensorStepper()
    if model == "GenericReference":
        return GenericReferenceStepper(config or {})
    raise ValueError(f"unknown plant-side FMU {model!r}")

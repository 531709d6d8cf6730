"""The model side of a controller FMU: initialize, step and state over plain values (no FMI).

A :class:`ControllerStepper` turns the values of the declared variables (name -> value, see
:mod:`fmu_controller.declaration`) into a :class:`~fmu_controller.controllers.Controller` and
advances it; the FMI side (``fmu_export.fmu_slaves``) owns the values, the FMI state machine
and the time grid, and hands the stepper a ``host`` with ``grid_time(t, h)`` (the host's time
snapped to its step grid) and ``warn(text)``. A bad value raises ValueError naming the variable
and its range (the FMI side reports it as a discard).

The control period is the host's communication step: ``step(v, t_k, h, host)`` calls
``ctrl.step(t_k, x(t_k), x_d(t_k))`` with the inputs the host set at ``t_k`` and writes ``u_k``
(held by the plant over ``[t_k, t_k + h]``; DESIGN.md "Discretisation and timing").
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from .declaration import REACHING_PARAMS, centre_names, configuration, declare

__all__ = ["ControllerStepper", "make_stepper"]


def _real(v: dict[str, Any], name: str, positive: bool) -> float:
    x = v[name]
    if not (isinstance(x, int | float) and math.isfinite(x)
            and (x > 0.0 if positive else x >= 0.0)):
        raise ValueError(f"parameter {name} = {x!r} is out of range: must be finite and "
                         f"{'> 0' if positive else '>= 0'}")
    return float(x)


def _finite(name: str, x: float) -> float:
    if not math.isfinite(x):
        raise ValueError(f"{name} = {x!r} is not finite")
    return x


def _option_changes(cfg, v: dict[str, Any]) -> dict[str, Any]:
    """The option fields of a ControllerConfig from the FMU parameters."""
    from .config import VELOCITY_SOURCES

    changes: dict[str, Any] = {}
    if cfg.reaching != "sign":
        changes["phi"] = tuple(_real(v, f"phi[{i + 1}]", False) for i in range(cfg.p))
    changes["g_floor"] = _real(v, "g_floor", False)
    vel = v["velocity"]
    if vel not in VELOCITY_SOURCES:
        raise ValueError(f"parameter velocity = {vel!r} is out of range: must be one of "
                         f"{list(VELOCITY_SOURCES)}")
    changes["velocity"] = vel
    changes["vel_tau"] = _real(v, "vel_tau", True)
    changes["diff_lipschitz"] = _real(v, "diff_lipschitz", True)
    changes["err_tau"] = _real(v, "err_tau", False)
    changes["leakage"] = _real(v, "leakage", False)
    if cfg.reaching == "fuzzy_super_twisting":
        for gain in ("a", "b"):
            changes[f"gain_{gain}0"] = tuple(_real(v, f"gain_{gain}0[{i + 1}]", False)
                                             for i in range(cfg.p))
    return changes


class ControllerStepper:
    """One controller FMU's model: its configuration, interface and controller object."""

    def __init__(self, model: str, config: dict[str, Any] | None = None) -> None:
        self.cfg0, self.iface, _ = configuration(model, config)
        self._declared = declare(model, config)
        self.ctrl = None
        self._period_warned = False
        p = self.cfg0.p
        self._x_names = list(self.iface.state)
        self._r_names = list(self.iface.reference)
        self._u_names = list(self.iface.control)
        self._s_names = [f"s[{i + 1}]" for i in range(p)]
        self._e_names = [f"e[{i + 1}]" for i in range(p)]
        self._a_names = [f"gain_a[{i + 1}]" for i in range(p)]
        self._b_names = [f"gain_b[{i + 1}]" for i in range(p)]

    # -------------------------------------------------------------- configuration
    def config_from_values(self, v: dict[str, Any]):
        """The ControllerConfig given by the parameter values ``v`` (validated)."""
        cfg = self.cfg0
        n, p, k = cfg.n, cfg.p, cfg.k

        def vec(base: str, positive: bool) -> tuple[float, ...]:
            return tuple(_real(v, f"{base}[{i + 1}]", positive) for i in range(p))

        changes: dict[str, Any] = {"lam": vec("lambda", True), "gamma_f": vec("gamma_f", False)}
        changes["gamma_g"] = tuple(tuple(_real(v, f"gamma_g[{i + 1},{j + 1}]", False)
                                         for j in range(k)) for i in range(p))
        for attr, pname, _ in REACHING_PARAMS.get(cfg.reaching, ()):
            changes[attr] = vec(pname, False)
        changes["g_hat0"] = tuple(
            tuple(_finite(f"parameter G_hat0[{i + 1},{j + 1}]", v[f"G_hat0[{i + 1},{j + 1}]"])
                  for j in range(k)) for i in range(p))
        changes.update(_option_changes(cfg, v))
        if self.iface.ranges == "arm":
            qr, dqr, sr = (_real(v, nm, True) for nm in ("q_range", "dq_range", "s_range"))
            state_r = [float(r) for r in cfg.state_radius]
            state_r[0:p] = [qr] * p
            state_r[p:2 * p] = [dqr] * p
            changes["state_radius"] = tuple(state_r)
            changes["s_radius"] = (sr,) * p
        else:
            changes["state_radius"] = tuple(_real(v, f"state_range[{i + 1}]", True)
                                            for i in range(n * p))
            changes["s_radius"] = tuple(_real(v, f"s_range[{i + 1}]", True) for i in range(p))
        xs, ss = centre_names(cfg, self.iface)
        xc = tuple(_finite(f"parameter {nm}", v[nm]) for nm in xs)
        sc = tuple(_finite(f"parameter {nm}", v[nm]) for nm in ss)
        changes["state_centre"] = xc if any(xc) else None
        changes["s_centre"] = sc if any(sc) else None
        try:
            return dataclasses.replace(cfg, **changes)
        except (ValueError, TypeError) as exc:
            raise ValueError(f"parameters rejected by the controller: {exc}") from exc

    def _make_controller(self, v: dict[str, Any]):
        from .controllers import make_controller

        cfg = self.config_from_values(v)
        try:
            return make_controller(cfg)
        except (ValueError, TypeError) as exc:
            raise ValueError(f"parameters rejected by the controller: {exc}") from exc

    # -------------------------------------------------------------- life cycle
    def initial_outputs(self, v: dict[str, Any], host: Any) -> None:
        """The outputs before the first step are their start values (nothing to compute)."""

    def initialize(self, v: dict[str, Any], host: Any) -> None:
        """Build the controller from the parameter values (ValueError on a bad one)."""
        period = v["sample_period"]
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f"parameter sample_period = {period!r} is out of range: must be "
                             "finite and > 0")
        self._period_warned = False
        self.ctrl = self._make_controller(v)
        self._warn_inert(v, host)

    def _warn_inert(self, v: dict[str, Any], host: Any) -> None:
        """Warn (status OK) for each parameter set away from its start value that has no
        effect in this configuration (the declaration's ``inert``, from
        :func:`fmu_controller.inert.inert_parameters`)."""
        for d in self._declared["variables"]:
            if d.get("inert") and d["causality"] == "parameter" and v[d["name"]] != d["start"]:
                host.warn(f"parameter {d['name']} = {v[d['name']]!r} has no effect in this "
                          "configuration (fmu_controller.inert); it is ignored")

    def _check_period(self, v: dict[str, Any], h: float, host: Any) -> None:
        """Warn once when the host's step is not ``sample_period``."""
        period = v["sample_period"]
        if self._period_warned or abs(h - period) <= 1e-6 * period:
            return
        self._period_warned = True
        host.warn(f"the communication step {h!r} s differs from sample_period = {period!r} s; "
                  "the control law runs at the communication step (with fmpy's simulate_fmu "
                  f"pass output_interval={period!r})")

    def step(self, v: dict[str, Any], t: float, h: float, host: Any) -> None:
        """One control period: read the inputs from ``v``, write ``u_k`` and the monitors."""
        xs = [v[name] for name in self._x_names]
        rs = [v[name] for name in self._r_names]
        if not math.isfinite(sum(xs) + sum(rs)):  # one check (an overflow rechecks each)
            for name in (*self._x_names, *self._r_names):
                if not math.isfinite(v[name]):
                    raise ValueError(f"input {name} = {v[name]!r} is not finite")
        ctrl = self.ctrl
        self._check_period(v, h, host)
        try:
            u = ctrl.step_values(host.grid_time(t, h), xs, rs)
        except ValueError as exc:
            raise ValueError(f"controller step failed: {exc}") from exc
        for name, x in zip(self._u_names, u):
            if not math.isfinite(x):
                raise ValueError(f"the controller produced a non-finite output {name} = {x!r}")
        bad = ctrl.first_non_finite()
        if bad is not None:  # the step is refused (discard), as the native controller does
            big = max((*self._x_names, *self._r_names), key=lambda nm: abs(v[nm]))
            raise ValueError(f"the step would leave the controller's {bad[0]} = {bad[1]!r} "
                             f"(largest input: {big} = {v[big]!r})")
        for name, x in zip(self._u_names, u):
            v[name] = x
        s, e, gains, sigma_min = ctrl.output_values()
        for i in range(len(self._s_names)):
            v[self._s_names[i]] = s[i]
            v[self._e_names[i]] = e[i]
            v[self._a_names[i]] = float(gains[i][0])
            v[self._b_names[i]] = float(gains[i][1])
        v["sigma_min_G"] = float(sigma_min)
        v["clipped_count"] = int(ctrl.clipped_count)

    def get_state(self) -> Any:
        """JSON-safe internal state (None before initialization)."""
        return None if self.ctrl is None else {"ctrl": self.ctrl.get_state()}

    def set_state(self, state: Any, v: dict[str, Any], host: Any) -> None:
        """Inverse of :meth:`get_state` (``v`` already holds the restored values)."""
        if state is None:
            self.ctrl = None
            return
        self.ctrl = self._make_controller(v)
        self.ctrl.set_state(state["ctrl"])


def make_stepper(model: str, config: dict[str, Any] | None = None) -> ControllerStepper:
    """The stepper of the controller FMU ``model`` (see :func:`declaration.declare`)."""
    return ControllerStepper(model, config)

"""FMI 2.0 co-simulation slaves of the controllers: IT2AFSTC, FSTC, FSMC, the presets beyond
the paper (IT2AFSTCsmooth, IT2AFSTCsmoothnoise, IT2AFSTCrobustG) and a generic one.

Thin adapters over :mod:`fmu_controller.controllers` (all FMI concerns live in
:mod:`fmu_export.pythonfmu_adapter`). The control period is the host's communication step: in
``do_step(t_k, h)`` the slave calls ``ctrl.step(t_k, x(t_k), x_d(t_k))`` with the inputs the host
set at ``t_k`` and publishes ``u_k``, which the plant holds over ``[t_k, t_k + h]``
(DESIGN.md "Discretisation and timing"). Outputs are therefore sampled-data values
(``variability="discrete"``) without direct feedthrough: they change in doStep only.

Parameters (fixed: they configure the controller built at exitInitializationMode):
``lambda[i]`` (eq. 7), ``gamma_f[i]``, ``gamma_g[i,j]`` (eq. 13), ``gamma_a[i]``, ``gamma_b[i]``
(eqs 21, 24; IT2AFSTC), ``alpha[i]``, ``beta[i]`` (eq. 35; FSTC), ``mu[i]`` (eq. 34; FSMC),
``G_hat0[i,j]`` (initial G-hat), the options beyond the paper (``phi[i]``, ``g_floor``,
``velocity``, ``vel_tau``, ``diff_lipschitz``; off in the paper's FMUs) and the universe radii
(``q_range``, ``dq_range``, ``s_range`` for the arm; ``state_range[i]``, ``s_range[i]`` for
generic controllers).
"""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any, ClassVar

if __package__ and "." in __package__:  # bundled inside an FMU as <unique>.fmu_controller
    from ..fmu_export.pythonfmu_adapter import (
        UNIT_DEFINITIONS,
        FmiAdapter,
        FmuFailure,
        Var,
        check_finite,
    )
else:  # pragma: no cover - used when the project is installed
    from fmu_export.pythonfmu_adapter import (
        UNIT_DEFINITIONS,
        FmiAdapter,
        FmuFailure,
        Var,
        check_finite,
    )

__all__ = [
    "FSMC",
    "FSTC",
    "IT2AFSTC",
    "IT2AFSTCrobustG",
    "IT2AFSTCsmooth",
    "IT2AFSTCsmoothnoise",
    "ControllerSlave",
    "GenericController",
    "Interface",
    "validate_generic_config",
]


@dataclasses.dataclass(frozen=True)
class Interface:
    """FMI names and units of a controller's inputs and outputs.

    ``state`` has n*p names ordered ``[x, x', ..., x^(n-1)]`` (blocks of p), ``reference``
    (n+1)*p names ``[x_d, ..., x_d^(n)]``, ``control`` k names. ``ranges`` is ``"arm"`` (scalar
    ``q_range``, ``dq_range``, ``s_range``) or ``"vector"`` (``state_range[i]``, ``s_range[i]``).
    """

    state: tuple[str, ...]
    reference: tuple[str, ...]
    control: tuple[str, ...]
    state_units: tuple[str | None, ...]
    reference_units: tuple[str | None, ...]
    control_unit: str | None
    ranges: str = "vector"


ARM_INTERFACE = Interface(
    state=("q[1]", "q[2]", "dq[1]", "dq[2]"),
    reference=("q_ref[1]", "q_ref[2]", "dq_ref[1]", "dq_ref[2]", "ddq_ref[1]", "ddq_ref[2]"),
    control=("u[1]", "u[2]"),
    state_units=("rad", "rad", "rad/s", "rad/s"),
    reference_units=("rad", "rad", "rad/s", "rad/s", "rad/s2", "rad/s2"),
    control_unit="N.m",
    ranges="arm",
)

_REACHING_PARAMS = {
    "fuzzy_super_twisting": (
        ("gamma_a", "gamma_a", "adaptation rate of the fuzzy gain a_i (eq. 21)"),
        ("gamma_b", "gamma_b", "adaptation rate of the fuzzy gain b_i (eq. 24)"),
    ),
    "super_twisting": (("alpha", "alpha", "integral super-twisting gain alpha_i (eq. 35)"),
                       ("beta", "beta", "proportional super-twisting gain beta_i (eq. 35)")),
    "sign": (("mu", "mu", "switching gain mu_i (eq. 34)"),),
}


def _option_variables(cfg, iface: Interface) -> list[Var]:
    """FMU parameters of the options beyond the paper (issue 13); their defaults are the
    configuration's (off for the paper's FMUs, so those run as published)."""
    p = cfg.p
    out: list[Var] = []
    s_unit = iface.state_units[(cfg.n - 1) * p] if p else None
    if cfg.reaching != "sign":
        for i in range(p):
            out.append(Var(f"phi[{i + 1}]", "Real", "parameter", cfg.phi_values[i],
                           unit=s_unit, min=0.0,
                           description=f"boundary layer of z_{i + 1}: z integrates "
                                       f"sat(s/phi); 0 = sign(s) as published (beyond the "
                                       "paper), >= 0"))
    out.append(Var("g_floor", "Real", "parameter", float(cfg.g_floor), unit="1", min=0.0,
                   description="G-hat projection: every rule's block row-diagonally dominant "
                               "with this margin, diagonal signs of G_hat0 kept, so sigma_min >= "
                               "g_floor/sqrt(p); 0 = off (beyond the paper), >= 0"))
    out.append(Var("velocity", "String", "parameter", cfg.velocity,
                   description="source of the velocity the controller uses: measured (as "
                               "published), lowpass (vel_tau) or levant (differentiator of the "
                               "measured position, diff_lipschitz); beyond the paper"))
    out.append(Var("vel_tau", "Real", "parameter", float(cfg.vel_tau), unit="s", min=0.0,
                   description="time constant of the velocity low-pass (> 0)"))
    out.append(Var("diff_lipschitz", "Real", "parameter", float(cfg.diff_lipschitz),
                   min=0.0, description="Lipschitz constant L of Levant's differentiator, a "
                                        "bound of |x''| (> 0)"))
    return out


def _option_changes(cfg, v: dict[str, Any]) -> dict[str, Any]:
    """The option fields of a ControllerConfig from the FMU parameters (FmuFailure on bad
    values, naming the parameter and its range)."""
    from .config import VELOCITY_SOURCES

    def real(name: str, positive: bool) -> float:
        x = v[name]
        if not (isinstance(x, int | float) and math.isfinite(x)
                and (x > 0.0 if positive else x >= 0.0)):
            raise FmuFailure(f"parameter {name} = {x!r} is out of range: must be finite and "
                             f"{'> 0' if positive else '>= 0'}")
        return float(x)

    changes: dict[str, Any] = {}
    if cfg.reaching != "sign":
        changes["phi"] = tuple(real(f"phi[{i + 1}]", False) for i in range(cfg.p))
    changes["g_floor"] = real("g_floor", False)
    vel = v["velocity"]
    if vel not in VELOCITY_SOURCES:
        raise FmuFailure(f"parameter velocity = {vel!r} is out of range: must be one of "
                         f"{list(VELOCITY_SOURCES)}")
    changes["velocity"] = vel
    changes["vel_tau"] = real("vel_tau", True)
    changes["diff_lipschitz"] = real("diff_lipschitz", True)
    return changes


def _controllers():
    """Import the controller module lazily (keeps this module importable for inspection)."""
    from . import controllers

    return controllers


def _interface_from_config(config: dict[str, Any], n: int, p: int, k: int) -> Interface:
    var = dict(config.get("fmu", {}).get("variables", {}))

    def default(base: str, orders: int) -> list[str]:
        # x[i], dx[i], ddx[i], ...: "d" repeated once per derivative order
        return ["d" * o + base + f"[{i + 1}]" for o in range(orders) for i in range(p)]

    state = tuple(var.get("state") or default("x", n))
    reference = tuple(var.get("reference") or default("x_ref", n + 1))
    control = tuple(var.get("control") or [f"u[{j + 1}]" for j in range(k)])
    su = tuple(var.get("state_units") or [None] * len(state))
    ru = tuple(var.get("reference_units") or [None] * len(reference))
    cu = var.get("control_unit")
    if len(state) != n * p:
        raise ValueError(f"[fmu.variables] state needs n*p = {n * p} names, got {len(state)}")
    if len(reference) != (n + 1) * p:
        raise ValueError(f"[fmu.variables] reference needs (n+1)*p = {(n + 1) * p} names, "
                         f"got {len(reference)}")
    if len(control) != k:
        raise ValueError(f"[fmu.variables] control needs k = {k} names, got {len(control)}")
    if len(su) != len(state) or len(ru) != len(reference):
        raise ValueError("[fmu.variables] state_units/reference_units must match the names")
    return Interface(state, reference, control, su, ru, cu, "vector")


def validate_generic_config(config: dict[str, Any]) -> None:
    """Raise ValueError unless ``config`` (parsed TOML) builds a working generic controller FMU."""
    if "controller" not in config:
        raise ValueError("the TOML needs a [controller] table (ControllerConfig fields)")
    cfg = _controllers().config_from_dict(dict(config["controller"]))
    iface = _interface_from_config(config, cfg.n, cfg.p, cfg.k)
    names = list(iface.state) + list(iface.reference) + list(iface.control)
    if len(set(names)) != len(names):
        raise ValueError("[fmu.variables]: variable names must be unique")
    units = dict(config.get("fmu", {}).get("units", {}))
    for u in [*iface.state_units, *iface.reference_units, iface.control_unit]:
        if u is not None and u not in UNIT_DEFINITIONS and u not in units:
            raise ValueError(f"unit {u!r} is neither predefined {sorted(UNIT_DEFINITIONS)} nor "
                             f"declared in [fmu.units]")
    _controllers().make_controller(cfg)


class ControllerSlave(FmiAdapter):
    """Adapter of one :class:`controllers.Controller` to FMI (base of the concrete slaves)."""

    #: paper configuration name for :func:`controllers.paper_config` (standard FMUs).
    config_name: ClassVar[str | None] = None
    #: JSON text of the parsed TOML (generic FMUs; set by build_fmus.py).
    fmu_config: ClassVar[str | None] = None

    # -------------------------------------------------------------- configuration
    def _base_config(self):
        c = _controllers()
        if self.fmu_config is not None:
            return c.config_from_dict(dict(json.loads(self.fmu_config)["controller"]))
        return c.paper_config(self.config_name)

    def _interface(self, cfg) -> Interface:
        if self.fmu_config is not None:
            return _interface_from_config(json.loads(self.fmu_config), cfg.n, cfg.p, cfg.k)
        return ARM_INTERFACE

    def __init__(self, **kwargs: Any) -> None:
        self.cfg0 = self._base_config()
        self.iface = self._interface(self.cfg0)
        self.ctrl = None
        self._period_warned = False
        if self.fmu_config is not None:
            extra = json.loads(self.fmu_config).get("fmu", {})
            if extra.get("description"):
                self.fmu_description = extra["description"]
        super().__init__(**kwargs)
        self._x_names = list(self.iface.state)
        self._r_names = list(self.iface.reference)
        self._u_names = list(self.iface.control)
        p = self.cfg0.p
        self._s_names = [f"s[{i + 1}]" for i in range(p)]
        self._e_names = [f"e[{i + 1}]" for i in range(p)]
        self._a_names = [f"gain_a[{i + 1}]" for i in range(p)]
        self._b_names = [f"gain_b[{i + 1}]" for i in range(p)]

    def _units(self) -> dict[str, dict[str, int]]:
        if self.fmu_config is None:
            return {}
        return dict(json.loads(self.fmu_config).get("fmu", {}).get("units", {}))

    def _variables(self) -> list[Var]:
        cfg = self.cfg0
        iface = self.iface
        n, p, k = cfg.n, cfg.p, cfg.k
        out: list[Var] = []
        for idx, name in enumerate(iface.state):
            order, ch = divmod(idx, p)
            out.append(Var(name, "Real", "input", 0.0, unit=iface.state_units[idx],
                           description=f"measured x^({order}), output {ch + 1}"))
        for idx, name in enumerate(iface.reference):
            order, ch = divmod(idx, p)
            out.append(Var(name, "Real", "input", 0.0, unit=iface.reference_units[idx],
                           description=f"reference x_d^({order}), output {ch + 1}"))
        e_unit = iface.state_units[0] if p else None
        s_unit = iface.state_units[(n - 1) * p] if p else None
        for j, name in enumerate(iface.control):
            out.append(Var(name, "Real", "output", 0.0, variability="discrete",
                           unit=iface.control_unit,
                           description=f"control input {j + 1}, held over the step (eq. 23)"))
        for i in range(p):
            out.append(Var(f"s[{i + 1}]", "Real", "output", 0.0, variability="discrete",
                           unit=iface.state_units[(n - 1) * p + i] or s_unit,
                           description=f"sliding surface s_{i + 1} (eq. 7) at the last step"))
        for i in range(p):
            out.append(Var(f"e[{i + 1}]", "Real", "output", 0.0, variability="discrete",
                           unit=iface.state_units[i] or e_unit,
                           description=f"tracking error e_{i + 1} = x_d - x at the last step"))
        for i in range(p):
            out.append(Var(f"gain_a[{i + 1}]", "Real", "output", 0.0, variability="discrete",
                           unit="1",
                           description=f"super-twisting gain a_{i + 1} (learned for IT2AFSTC, "
                                       f"alpha for FSTC, mu for FSMC)"))
        for i in range(p):
            out.append(Var(f"gain_b[{i + 1}]", "Real", "output", 0.0, variability="discrete",
                           unit="1",
                           description=f"super-twisting gain b_{i + 1} (learned for IT2AFSTC, "
                                       f"beta for FSTC, 0 for FSMC)"))
        out.append(Var("sigma_min_G", "Real", "output", 0.0, variability="discrete", unit="1",
                       description="smallest singular value of G-hat at the last step"))
        out.append(Var("clipped_count", "Integer", "output", 0,
                       description="number of fuzzy inputs clipped at their universe "
                                   "in the last step"))
        # parameters
        out.append(Var("sample_period", "Real", "parameter", float(self.fmu_experiment[2]),
                       unit="s", min=0.0,
                       description="control period the controller is designed for (s, > 0); "
                                   "the law runs at the host's communication step, and a "
                                   "warning is logged once when that step differs"))
        for i in range(p):
            out.append(Var(f"lambda[{i + 1}]", "Real", "parameter", float(cfg.lam[i]),
                           unit="1/s", min=0.0,
                           description=f"sliding-surface slope lambda_{i + 1} (eq. 7), > 0"))
        for i in range(p):
            out.append(Var(f"gamma_f[{i + 1}]", "Real", "parameter", float(cfg.gamma_f[i]),
                           unit="1", min=0.0,
                           description=f"adaptation rate of F-hat_{i + 1} (eq. 13), >= 0"))
        for i in range(p):
            for j in range(k):
                out.append(Var(f"gamma_g[{i + 1},{j + 1}]", "Real", "parameter",
                               float(cfg.gamma_g[i][j]), unit="1", min=0.0,
                               description=f"adaptation rate of G-hat_{i + 1}{j + 1} (eq. 13), "
                                           ">= 0"))
        for attr, pname, desc in _REACHING_PARAMS.get(cfg.reaching, ()):
            for i in range(p):
                out.append(Var(f"{pname}[{i + 1}]", "Real", "parameter",
                               float(getattr(cfg, attr)[i]), unit="1", min=0.0,
                               description=desc + ", >= 0"))
        out += _option_variables(cfg, iface)
        for i in range(p):
            for j in range(k):
                out.append(Var(f"G_hat0[{i + 1},{j + 1}]", "Real", "parameter",
                               float(cfg.g_hat0[i][j]), unit="1",
                               description=f"initial value of G-hat_{i + 1}{j + 1}"))
        sr = [float(r) for r in cfg.state_radius]
        if iface.ranges == "arm":
            out.append(Var("q_range", "Real", "parameter", sr[0], unit="rad", min=0.0,
                           description="radius r of the universe [-r, r] of q1, q2 (> 0)"))
            out.append(Var("dq_range", "Real", "parameter", sr[p], unit="rad/s", min=0.0,
                           description="radius r of the universe [-r, r] of dq1, dq2 (> 0)"))
            out.append(Var("s_range", "Real", "parameter", float(cfg.s_radius[0]), min=0.0,
                           unit=iface.state_units[(n - 1) * p],
                           description="radius r of the universe [-r, r] of s1, s2 (> 0)"))
        else:
            for idx, name in enumerate(iface.state):
                out.append(Var(f"state_range[{idx + 1}]", "Real", "parameter", sr[idx],
                               unit=iface.state_units[idx], min=0.0,
                               description=f"radius of the universe of {name} (> 0)"))
            for i in range(p):
                out.append(Var(f"s_range[{i + 1}]", "Real", "parameter",
                               float(cfg.s_radius[i]), unit=iface.state_units[(n - 1) * p + i],
                               min=0.0, description=f"radius of the universe of s_{i + 1} (> 0)"))
        xc = cfg.state_centre or (0.0,) * (n * p)
        sc = cfg.s_centre or (0.0,) * p
        for idx, name in enumerate(self._centre_names()[0]):
            out.append(Var(name, "Real", "parameter", float(xc[idx]),
                           unit=iface.state_units[idx],
                           description=f"centre c of the universe [c - r, c + r] of "
                                       f"{iface.state[idx]} (0: the paper's [-r, r])"))
        for i, name in enumerate(self._centre_names()[1]):
            out.append(Var(name, "Real", "parameter", float(sc[i]),
                           unit=iface.state_units[(n - 1) * p + i],
                           description=f"centre of the universe of s_{i + 1} (0: [-r, r])"))
        return out

    def _centre_names(self) -> tuple[list[str], list[str]]:
        """FMI names of the universe centres: ``q_centre[i]``, ``dq_centre[i]`` (arm) or
        ``state_centre[i]`` (generic), and ``s_centre[i]``."""
        n, p = self.cfg0.n, self.cfg0.p
        if self.iface.ranges == "arm":
            xs = [f"q_centre[{i + 1}]" for i in range(p)] + [f"dq_centre[{i + 1}]"
                                                              for i in range(p)]
        else:
            xs = [f"state_centre[{i + 1}]" for i in range(n * p)]
        return xs, [f"s_centre[{i + 1}]" for i in range(p)]

    def to_xml(self, model_options: dict[str, str] | None = None):  # noqa: D102
        extra = self._units()
        added = [u for u in extra if u not in UNIT_DEFINITIONS]
        for u in added:
            UNIT_DEFINITIONS[u] = {b: int(e) for b, e in dict(extra[u]).items()}
        try:
            return super().to_xml(model_options)
        finally:
            for u in added:
                UNIT_DEFINITIONS.pop(u, None)

    # -------------------------------------------------------------- life cycle
    def _config_from_parameters(self):
        """The ControllerConfig given by the current parameter values (validated)."""
        cfg = self.cfg0
        v = self.v
        n, p, k = cfg.n, cfg.p, cfg.k

        def vec(base: str, positive: bool) -> tuple[float, ...]:
            vals = []
            for i in range(p):
                name = f"{base}[{i + 1}]"
                x = v[name]
                ok = math.isfinite(x) and (x > 0.0 if positive else x >= 0.0)
                if not ok:
                    raise FmuFailure(f"parameter {name} = {x!r} is out of range: must be finite "
                                     f"and {'> 0' if positive else '>= 0'}")
                vals.append(x)
            return tuple(vals)

        changes: dict[str, Any] = {"lam": vec("lambda", True), "gamma_f": vec("gamma_f", False)}
        gg = []
        for i in range(p):
            row = []
            for j in range(k):
                name = f"gamma_g[{i + 1},{j + 1}]"
                x = v[name]
                if not (math.isfinite(x) and x >= 0.0):
                    raise FmuFailure(f"parameter {name} = {x!r} is out of range: must be finite "
                                     "and >= 0")
                row.append(x)
            gg.append(tuple(row))
        changes["gamma_g"] = tuple(gg)
        for attr, pname, _ in _REACHING_PARAMS.get(cfg.reaching, ()):
            changes[attr] = vec(pname, False)
        g0 = []
        for i in range(p):
            g0.append(tuple(check_finite(f"parameter G_hat0[{i + 1},{j + 1}]",
                                         v[f"G_hat0[{i + 1},{j + 1}]"]) for j in range(k)))
        changes["g_hat0"] = tuple(g0)
        changes.update(_option_changes(cfg, v))

        def radius(name: str) -> float:
            x = v[name]
            if not (math.isfinite(x) and x > 0.0):
                raise FmuFailure(f"parameter {name} = {x!r} is out of range: must be finite "
                                 "and > 0")
            return x

        if self.iface.ranges == "arm":
            qr, dqr, sr = radius("q_range"), radius("dq_range"), radius("s_range")
            state_r = list(float(r) for r in cfg.state_radius)
            state_r[0:p] = [qr] * p
            state_r[p:2 * p] = [dqr] * p
            changes["state_radius"] = tuple(state_r)
            changes["s_radius"] = (sr,) * p
        else:
            changes["state_radius"] = tuple(radius(f"state_range[{i + 1}]")
                                            for i in range(n * p))
            changes["s_radius"] = tuple(radius(f"s_range[{i + 1}]") for i in range(p))
        xs, ss = self._centre_names()
        xc = tuple(check_finite(f"parameter {nm}", v[nm]) for nm in xs)
        sc = tuple(check_finite(f"parameter {nm}", v[nm]) for nm in ss)
        changes["state_centre"] = xc if any(xc) else None
        changes["s_centre"] = sc if any(sc) else None
        try:
            return dataclasses.replace(cfg, **changes)
        except (ValueError, TypeError) as exc:
            raise FmuFailure(f"parameters rejected by the controller: {exc}") from exc

    def _make_controller(self):
        cfg = self._config_from_parameters()
        try:
            return _controllers().make_controller(cfg)
        except (ValueError, TypeError) as exc:
            raise FmuFailure(f"parameters rejected by the controller: {exc}") from exc

    def _initialize(self) -> None:
        period = self.v["sample_period"]
        if not (math.isfinite(period) and period > 0.0):
            raise FmuFailure(f"parameter sample_period = {period!r} is out of range: must be "
                             "finite and > 0")
        self._period_warned = False
        self.ctrl = self._make_controller()

    def _check_period(self, h: float) -> None:
        """Warn once (logger and stderr) when the host's step is not ``sample_period``."""
        period = self.v["sample_period"]
        if self._period_warned or abs(h - period) <= 1e-6 * period:
            return
        self._period_warned = True
        text = (f"{type(self).__name__} instance '{self.instance_name}': the communication "
                f"step {h!r} s differs from sample_period = {period!r} s; the control law "
                f"runs at the communication step (with fmpy's simulate_fmu pass "
                f"output_interval={period!r})")
        self.warn(text)

    def _step(self, t: float, h: float) -> None:
        v = self.v
        xs = [v[name] for name in self._x_names]
        rs = [v[name] for name in self._r_names]
        if not math.isfinite(sum(xs) + sum(rs)):  # one check (an overflow rechecks each)
            for name in (*self._x_names, *self._r_names):
                if not math.isfinite(v[name]):
                    raise FmuFailure(f"input {name} = {v[name]!r} is not finite")
        ctrl = self.ctrl
        self._check_period(h)
        try:
            u = ctrl.step_values(self.grid_time(t, h), xs, rs)
        except ValueError as exc:
            raise FmuFailure(f"controller step failed: {exc}") from exc
        for name, x in zip(self._u_names, u):
            if not math.isfinite(x):
                raise FmuFailure(f"the controller produced a non-finite output {name} = {x!r}")
            v[name] = x
        s, e, gains, sigma_min = ctrl.output_values()
        for i in range(len(self._s_names)):
            v[self._s_names[i]] = s[i]
            v[self._e_names[i]] = e[i]
            v[self._a_names[i]] = float(gains[i][0])
            v[self._b_names[i]] = float(gains[i][1])
        v["sigma_min_G"] = float(sigma_min)
        v["clipped_count"] = int(ctrl.clipped_count)

    def _model_state(self) -> Any:
        return None if self.ctrl is None else {"ctrl": self.ctrl.get_state()}

    def _restore_model_state(self, state: Any) -> None:
        if state is None:
            self.ctrl = None
            return
        self.ctrl = self._make_controller()
        self.ctrl.set_state(state["ctrl"])


class IT2AFSTC(ControllerSlave):
    """IT2-AFSTC of the paper (Table 1 configuration): IT2 fuzzy F/G, fuzzy super-twisting."""

    config_name = "IT2-AFSTC"
    fmu_description = (
        "Interval type-2 fuzzy adaptive super-twisting controller (IT2-AFSTC) for the two-link "
        "arm, paper configuration (Table 1); sampled-data, control period = communication step"
    )


class FSTC(ControllerSlave):
    """Baseline FSTC (eq. 35): type-1 adaptive fuzzy F/G with fixed super-twisting gains."""

    config_name = "FSTC"
    fmu_description = (
        "Type-1 fuzzy adaptive controller with fixed-gain super-twisting reaching law (FSTC, "
        "eq. 35) for the two-link arm, paper configuration"
    )


class FSMC(ControllerSlave):
    """Baseline FSMC (eq. 34): type-1 adaptive fuzzy F/G with a sign reaching law."""

    config_name = "FSMC"
    fmu_description = (
        "Type-1 fuzzy adaptive sliding-mode controller (FSMC, eq. 34) for the two-link arm, "
        "paper configuration"
    )


class IT2AFSTCsmooth(ControllerSlave):
    """Preset IT2-AFSTC-smooth (beyond the paper, issue 13)."""

    config_name = "IT2-AFSTC-smooth"
    fmu_description = (
        "IT2-AFSTC preset beyond the paper: s universe 0.05, boundary layer phi = 1 of z, "
        "gamma_a / 4, low-passed velocity (10 ms); tracks like IT2-AFSTC, as smooth as FSTC"
    )


class IT2AFSTCsmoothnoise(ControllerSlave):
    """Preset IT2-AFSTC-smooth-noise (beyond the paper, issue 13)."""

    config_name = "IT2-AFSTC-smooth-noise"
    fmu_description = (
        "IT2-AFSTC preset beyond the paper for a velocity noise of about 1e-3 rad/s: as "
        "IT2-AFSTC-smooth with gamma_a = 0 and gamma_b / 4"
    )


class IT2AFSTCrobustG(ControllerSlave):
    """Preset IT2-AFSTC-robust-G (beyond the paper, issue 13)."""

    config_name = "IT2-AFSTC-robust-G"
    fmu_description = (
        "IT2-AFSTC preset beyond the paper for a poor initial G-hat: as IT2-AFSTC-smooth with "
        "the measured velocity, gamma_g x 1000 and the G-hat projection g_floor = 0.5"
    )


class GenericController(ControllerSlave):
    """Controller of another system of the class, configured by a TOML file (``fmu_config``)."""

    fmu_description = "Adaptive fuzzy sliding-mode controller configured from a TOML file"


"""The FMU declaration of every controller FMU, as plain data (no FMI code, no fmu_export).

One declaration per FMU, built in-process from its configuration: the paper's controllers and
the presets (:data:`FMUS`: FMU name -> ``paper_config`` name and description) and a controller
of another system configured by a TOML (``GenericController``). :func:`declare` returns a
plain dict (the schema ``fmu_export.declaration`` reads and checks; both kinds of FMU are
rendered from it):

* ``model``, ``description``, ``experiment`` ``(start, stop, step)`` (DefaultExperiment);
* ``variables``: one dict per scalar variable in value-reference order, made by :func:`var`
  (``name``, ``type``, ``causality``, ``start`` and optionally ``variability``, ``initial``,
  ``unit``, ``min``, ``max``, ``description``, ``depends`` / ``init_depends`` (the
  ModelStructure: the inputs an output depends on, the parameters a calculated output is
  computed from) and ``inert`` (the parameter has no effect in this configuration));
* ``units``: unit definitions beyond the standard table (a TOML's ``[fmu.units]``);
* ``options``: the co-simulation capabilities the model has (kind-independent);
* ``config``: the controller configuration (``ControllerConfig.to_dict()``) and ``interface``
  (:class:`Interface`), which the native build renders into ``controller_config.h``.

The interface of a TOML controller (names and units of its inputs and outputs) is derived in
one function, :func:`interface_from_config`.
"""

from __future__ import annotations

import dataclasses
from typing import Any

__all__ = ["ARM_INTERFACE", "EXPERIMENT", "FMUS", "OPTIONS", "Interface", "declare",
           "interface_from_config", "validate_generic_config", "var"]

#: The DefaultExperiment of the controller FMUs (the paper's 20 s run at 1 ms).
EXPERIMENT = (0.0, 20.0, 1e-3)

#: What the model supports, whatever the kind: state save/restore, variable steps.
OPTIONS = {
    "needsExecutionTool": False,
    "canHandleVariableCommunicationStepSize": True,
    "canInterpolateInputs": False,
    "canBeInstantiatedOnlyOncePerProcess": False,
    "canGetAndSetFMUstate": True,
    "canSerializeFMUstate": True,
}

#: FMU name -> (``paper_config`` name, description) of the standard controller FMUs.
FMUS: dict[str, tuple[str, str]] = {
    "IT2AFSTC": ("IT2-AFSTC", (
        "Interval type-2 fuzzy adaptive super-twisting controller (IT2-AFSTC) for the two-link "
        "arm, paper configuration (Table 1); sampled-data, control period = communication step")),
    "FSTC": ("FSTC", (
        "Type-1 fuzzy adaptive controller with fixed-gain super-twisting reaching law (FSTC, "
        "eq. 35) for the two-link arm, paper configuration")),
    "FSMC": ("FSMC", (
        "Type-1 fuzzy adaptive sliding-mode controller (FSMC, eq. 34) for the two-link arm, "
        "paper configuration")),
    "IT2AFSTCsmooth": ("IT2-AFSTC-smooth", (
        "IT2-AFSTC preset beyond the paper: s universe 0.05, boundary layer phi = 1 of z, "
        "gamma_a / 4, low-passed velocity (10 ms); tracks like IT2-AFSTC, as smooth as FSTC")),
    "IT2AFSTCsmoothnoise": ("IT2-AFSTC-smooth-noise", (
        "IT2-AFSTC preset beyond the paper for a velocity noise of about 1e-3 rad/s: as "
        "IT2-AFSTC-smooth with gamma_a = 0 and gamma_b / 4")),
    "IT2AFSTCrobustG": ("IT2-AFSTC-robust-G", (
        "IT2-AFSTC preset beyond the paper for a poor initial G-hat: as IT2-AFSTC-smooth with "
        "the measured velocity, gamma_g x 1000 and the G-hat projection g_floor = 0.5")),
}
_GENERIC_DESCRIPTION = "Adaptive fuzzy sliding-mode controller configured from a TOML file"

_FIELDS = {"variability", "initial", "unit", "description", "min", "max", "depends",
           "init_depends", "inert"}


def var(name: str, type: str, causality: str, start: Any = None, **fields: Any) -> dict:
    """One declared scalar variable as a plain dict (see the module docstring)."""
    unknown = set(fields) - _FIELDS
    if unknown:
        raise TypeError(f"variable {name}: unknown field(s) {sorted(unknown)}")
    return {"name": name, "type": type, "causality": causality, "start": start, **fields}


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

#: Reaching law -> its gain parameters (ControllerConfig field, FMI base name, description).
REACHING_PARAMS = {
    "fuzzy_super_twisting": (
        ("gamma_a", "gamma_a", "adaptation rate of the fuzzy gain a_i (eq. 21)"),
        ("gamma_b", "gamma_b", "adaptation rate of the fuzzy gain b_i (eq. 24)"),
    ),
    "super_twisting": (("alpha", "alpha", "integral super-twisting gain alpha_i (eq. 35)"),
                       ("beta", "beta", "proportional super-twisting gain beta_i (eq. 35)")),
    "sign": (("mu", "mu", "switching gain mu_i (eq. 34)"),),
}


def interface_from_config(config: dict[str, Any], n: int, p: int, k: int) -> Interface:
    """The FMU interface of a TOML controller: ``[fmu.variables]`` or the default names
    ``x[i]``, ``dx[i]``, ... (one ``d`` per derivative order), ``x_ref[i]``, ..., ``u[j]``
    (read by the one reader, :func:`fmu_controller.toml_config.interface_names`)."""
    from .toml_config import interface_names

    names = interface_names(config, n, p, k)
    return Interface(names.state, names.reference, names.control, names.state_units,
                     names.reference_units, names.control_unit, "vector")


def configuration(model: str, config: dict[str, Any] | None = None):
    """``(ControllerConfig, Interface, description)`` of the controller FMU ``model`` (a name
    of :data:`FMUS`, or ``GenericController`` with the parsed TOML ``config``)."""
    from . import config as _config

    if model in FMUS:
        name, description = FMUS[model]
        return _config.paper_config(name), ARM_INTERFACE, description
    if model != "GenericController" or config is None:
        raise ValueError(f"unknown controller FMU {model!r}; known: {sorted(FMUS)} or "
                         "GenericController with a configuration")
    from .toml_config import read_controller_toml

    read = read_controller_toml(config)
    cfg, names = read.config, read.interface
    iface = Interface(names.state, names.reference, names.control, names.state_units,
                      names.reference_units, names.control_unit, "vector")
    description = read.description or _GENERIC_DESCRIPTION
    return cfg, iface, description


def validate_generic_config(config: dict[str, Any], known_units: Any = ()) -> None:
    """Raise ValueError unless ``config`` (parsed TOML) builds a working generic controller
    (``known_units``: the unit names predefined by the renderer)."""
    from .controllers import make_controller

    cfg, iface, _ = configuration("GenericController", config)
    names = list(iface.state) + list(iface.reference) + list(iface.control)
    if len(set(names)) != len(names):
        raise ValueError("[fmu.variables]: variable names must be unique")
    units = dict(config.get("fmu", {}).get("units", {}))
    for u in [*iface.state_units, *iface.reference_units, iface.control_unit]:
        if u is not None and u not in known_units and u not in units:
            raise ValueError(f"unit {u!r} is neither predefined {sorted(known_units)} nor "
                             f"declared in [fmu.units]")
    make_controller(cfg)


def centre_names(cfg, iface: Interface) -> tuple[list[str], list[str]]:
    """FMI names of the universe centres: ``q_centre[i]``, ``dq_centre[i]`` (arm) or
    ``state_centre[i]`` (generic), and ``s_centre[i]``."""
    n, p = cfg.n, cfg.p
    if iface.ranges == "arm":
        xs = [f"q_centre[{i + 1}]" for i in range(p)] + [f"dq_centre[{i + 1}]"
                                                          for i in range(p)]
    else:
        xs = [f"state_centre[{i + 1}]" for i in range(n * p)]
    return xs, [f"s_centre[{i + 1}]" for i in range(p)]


def _option_variables(cfg, iface: Interface) -> list[dict]:
    """FMU parameters of the options beyond the paper (issue 13); their defaults are the
    configuration's (off for the paper's FMUs, so those run as published)."""
    p = cfg.p
    out: list[dict] = []
    s_unit = iface.state_units[(cfg.n - 1) * p] if p else None
    if cfg.reaching != "sign":
        for i in range(p):
            out.append(var(f"phi[{i + 1}]", "Real", "parameter", cfg.phi_values[i],
                           unit=s_unit, min=0.0,
                           description=f"boundary layer of z_{i + 1}: z integrates "
                                       f"sat(s/phi); 0 = sign(s) as published (beyond the "
                                       "paper), >= 0"))
    out.append(var("g_floor", "Real", "parameter", float(cfg.g_floor), unit="1", min=0.0,
                   description="G-hat projection: every rule's block row-diagonally dominant "
                               "with this margin, diagonal signs of G_hat0 kept, so sigma_min >= "
                               "g_floor/sqrt(p); 0 = off (beyond the paper), >= 0"))
    out.append(var("velocity", "String", "parameter", cfg.velocity,
                   description="source of the velocity the controller uses: measured (as "
                               "published), lowpass (vel_tau) or levant (differentiator of the "
                               "measured position, diff_lipschitz); beyond the paper"))
    out.append(var("vel_tau", "Real", "parameter", float(cfg.vel_tau), unit="s", min=0.0,
                   description="time constant of the velocity low-pass (> 0)"))
    out.append(var("diff_lipschitz", "Real", "parameter", float(cfg.diff_lipschitz),
                   min=0.0, description="Lipschitz constant L of Levant's differentiator, a "
                                        "bound of |x''| (> 0)"))
    return out


def _io_variables(cfg, iface: Interface) -> list[dict]:
    n, p = cfg.n, cfg.p
    out: list[dict] = []
    for idx, name in enumerate(iface.state):
        order, ch = divmod(idx, p)
        out.append(var(name, "Real", "input", 0.0, unit=iface.state_units[idx],
                       description=f"measured x^({order}), output {ch + 1}"))
    for idx, name in enumerate(iface.reference):
        order, ch = divmod(idx, p)
        out.append(var(name, "Real", "input", 0.0, unit=iface.reference_units[idx],
                       description=f"reference x_d^({order}), output {ch + 1}"))
    e_unit = iface.state_units[0] if p else None
    s_unit = iface.state_units[(n - 1) * p] if p else None
    for j, name in enumerate(iface.control):
        out.append(var(name, "Real", "output", 0.0, variability="discrete",
                       unit=iface.control_unit,
                       description=f"control input {j + 1}, held over the step (eq. 23)"))
    for i in range(p):
        out.append(var(f"s[{i + 1}]", "Real", "output", 0.0, variability="discrete",
                       unit=iface.state_units[(n - 1) * p + i] or s_unit,
                       description=f"sliding surface s_{i + 1} (eq. 7) at the last step"))
    for i in range(p):
        out.append(var(f"e[{i + 1}]", "Real", "output", 0.0, variability="discrete",
                       unit=iface.state_units[i] or e_unit,
                       description=f"tracking error e_{i + 1} = x_d - x at the last step"))
    for i in range(p):
        out.append(var(f"gain_a[{i + 1}]", "Real", "output", 0.0, variability="discrete",
                       unit="1",
                       description=f"super-twisting gain a_{i + 1} (learned for IT2AFSTC, "
                                   f"alpha for FSTC, mu for FSMC)"))
    for i in range(p):
        out.append(var(f"gain_b[{i + 1}]", "Real", "output", 0.0, variability="discrete",
                       unit="1",
                       description=f"super-twisting gain b_{i + 1} (learned for IT2AFSTC, "
                                   f"beta for FSTC, 0 for FSMC)"))
    out.append(var("sigma_min_G", "Real", "output", 0.0, variability="discrete", unit="1",
                   description="smallest singular value of G-hat at the last step"))
    out.append(var("clipped_count", "Integer", "output", 0,
                   description="number of fuzzy inputs clipped at their universe "
                               "in the last step"))
    return out


def _parameters(cfg, iface: Interface) -> list[dict]:
    n, p, k = cfg.n, cfg.p, cfg.k
    out = [var("sample_period", "Real", "parameter", float(EXPERIMENT[2]), unit="s", min=0.0,
               description="control period the controller is designed for (s, > 0); "
                           "the law runs at the host's communication step, and a "
                           "warning is logged once when that step differs")]
    for i in range(p):
        out.append(var(f"lambda[{i + 1}]", "Real", "parameter", float(cfg.lam[i]),
                       unit="1/s", min=0.0,
                       description=f"sliding-surface slope lambda_{i + 1} (eq. 7), > 0"))
    for i in range(p):
        out.append(var(f"gamma_f[{i + 1}]", "Real", "parameter", float(cfg.gamma_f[i]),
                       unit="1", min=0.0,
                       description=f"adaptation rate of F-hat_{i + 1} (eq. 13), >= 0"))
    for i in range(p):
        for j in range(k):
            out.append(var(f"gamma_g[{i + 1},{j + 1}]", "Real", "parameter",
                           float(cfg.gamma_g[i][j]), unit="1", min=0.0,
                           description=f"adaptation rate of G-hat_{i + 1}{j + 1} (eq. 13), "
                                       ">= 0"))
    for attr, pname, desc in REACHING_PARAMS.get(cfg.reaching, ()):
        for i in range(p):
            out.append(var(f"{pname}[{i + 1}]", "Real", "parameter",
                           float(getattr(cfg, attr)[i]), unit="1", min=0.0,
                           description=desc + ", >= 0"))
    out += _option_variables(cfg, iface)
    for i in range(p):
        for j in range(k):
            out.append(var(f"G_hat0[{i + 1},{j + 1}]", "Real", "parameter",
                           float(cfg.g_hat0[i][j]), unit="1",
                           description=f"initial value of G-hat_{i + 1}{j + 1}"))
    sr = [float(r) for r in cfg.state_radius]
    if iface.ranges == "arm":
        out.append(var("q_range", "Real", "parameter", sr[0], unit="rad", min=0.0,
                       description="radius r of the universe [-r, r] of q1, q2 (> 0)"))
        out.append(var("dq_range", "Real", "parameter", sr[p], unit="rad/s", min=0.0,
                       description="radius r of the universe [-r, r] of dq1, dq2 (> 0)"))
        out.append(var("s_range", "Real", "parameter", float(cfg.s_radius[0]), min=0.0,
                       unit=iface.state_units[(n - 1) * p],
                       description="radius r of the universe [-r, r] of s1, s2 (> 0)"))
    else:
        for idx, name in enumerate(iface.state):
            out.append(var(f"state_range[{idx + 1}]", "Real", "parameter", sr[idx],
                           unit=iface.state_units[idx], min=0.0,
                           description=f"radius of the universe of {name} (> 0)"))
        for i in range(p):
            out.append(var(f"s_range[{i + 1}]", "Real", "parameter",
                           float(cfg.s_radius[i]), unit=iface.state_units[(n - 1) * p + i],
                           min=0.0, description=f"radius of the universe of s_{i + 1} (> 0)"))
    xc = cfg.state_centre or (0.0,) * (n * p)
    sc = cfg.s_centre or (0.0,) * p
    xs, ss = centre_names(cfg, iface)
    for idx, name in enumerate(xs):
        out.append(var(name, "Real", "parameter", float(xc[idx]),
                       unit=iface.state_units[idx],
                       description=f"centre c of the universe [c - r, c + r] of "
                                   f"{iface.state[idx]} (0: the paper's [-r, r])"))
    for i, name in enumerate(ss):
        out.append(var(name, "Real", "parameter", float(sc[i]),
                       unit=iface.state_units[(n - 1) * p + i],
                       description=f"centre of the universe of s_{i + 1} (0: [-r, r])"))
    # last, so every earlier value reference stays as recorded before them (issue 22)
    out.append(var("err_tau", "Real", "parameter", float(cfg.err_tau), unit="s", min=0.0,
                   description="time constant of the low-pass of the tracking errors before s "
                               "and delta; 0 = off, as published (beyond the paper), >= 0"))
    out.append(var("leakage", "Real", "parameter", float(cfg.leakage), unit="1/s", min=0.0,
                   description="sigma-modification of every adaptation law towards the initial "
                               "estimate, theta' = law - leakage (theta - theta0); 0 = off, as "
                               "published (beyond the paper), >= 0"))
    if cfg.reaching == "fuzzy_super_twisting":  # after them, for the same reason
        a0, b0 = cfg.gain0_values
        for gain, vals, what in (("a", a0, "alpha"), ("b", b0, "beta")):
            for i in range(p):
                out.append(var(f"gain_{gain}0[{i + 1}]", "Real", "parameter", float(vals[i]),
                               unit="1", min=0.0,
                               description=f"the super-twisting gain {gain}_{i + 1} the fuzzy "
                                           f"gain system starts from (FSTC's {what}); 0 = "
                                           "theta = 0, as published (beyond the paper), >= 0"))
    return out


def declare(model: str, config: dict[str, Any] | None = None) -> dict[str, Any]:
    """The declaration (plain dict, see the module docstring) of the controller FMU ``model``:
    a name of :data:`FMUS`, or ``GenericController`` with the parsed TOML ``config``."""
    from .inert import fmu_parameter_names, inert_parameters

    cfg, iface, description = configuration(model, config)
    units = dict((config or {}).get("fmu", {}).get("units", {}))
    inert = fmu_parameter_names(inert_parameters(cfg), cfg.p, iface.ranges)
    parameters = [dict(d, inert=True) if d["name"] in inert else d
                  for d in _parameters(cfg, iface)]
    return {
        "model": model,
        "description": description,
        "experiment": EXPERIMENT,
        "variables": _io_variables(cfg, iface) + parameters,
        "units": {u: {b: int(e) for b, e in dict(d).items()} for u, d in units.items()},
        "options": dict(OPTIONS),
        "config": cfg.to_dict(),
        "interface": iface,
    }

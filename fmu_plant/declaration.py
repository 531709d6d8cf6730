"""The FMU declaration of every plant-side FMU, as plain data (no FMI code, no fmu_export).

The FMUs: ``TwoLinkArm`` (the paper's arm, eqs 30-32), ``Reference`` (the paper's sinusoids),
``Sensor`` (noise, quantisation, delay) and ``GenericReference`` (the reference of a TOML
controller). :func:`declare` returns the same plain-dict schema as
:func:`fmu_controller.declaration.declare` (``model``, ``description``, ``experiment``,
``variables``, ``units``, ``options``); variables are made by :func:`var`.

TwoLinkArm alone: its defaults are the nominal arm (masses constant, no disturbance, the
Lagrangian Coriolis matrix), which conserves energy, so the FMU runs its DefaultExperiment by
itself (u = 0) to the end with bounded outputs. The paper's plant (mass variation and
disturbance of section 5.2, the printed Coriolis matrix) is what the study, its SSPs and the
campaigns set explicitly (:data:`PAPER_ARM`); the amplitudes' defaults stay the paper's, so
switching ``mass_variation`` / ``disturbance`` on gives section 5.2.
"""

from __future__ import annotations

from typing import Any

from .arm import ArmParams

__all__ = ["EXPERIMENT", "FMUS", "MAX_SUBSTEP", "MAX_SUBSTEPS", "MIN_SUBSTEP", "OPTIONS",
           "PAPER_ARM", "SIGNAL_PARAMS", "declare", "reference_names", "var"]

#: The DefaultExperiment of the plant-side FMUs.
EXPERIMENT = (0.0, 20.0, 1e-3)

#: What the models support, whatever the kind.
OPTIONS = {
    "needsExecutionTool": False,
    "canHandleVariableCommunicationStepSize": True,
    "canInterpolateInputs": False,
    "canBeInstantiatedOnlyOncePerProcess": False,
    "canGetAndSetFMUstate": True,
    "canSerializeFMUstate": True,
}

#: Bounds of the arm's ``substep`` parameter (s) and of the internal steps per doStep: a
#: smaller substep or a longer communication step would make one doStep practically unbounded.
MIN_SUBSTEP = 1e-7
MAX_SUBSTEP = 1.0
MAX_SUBSTEPS = 100_000

X_NAMES = ("q[1]", "q[2]", "dq[1]", "dq[2]")
X0_NAMES = ("q0[1]", "q0[2]", "dq0[1]", "dq0[2]")
X_UNITS = ("rad", "rad", "rad/s", "rad/s")
MEAS_NAMES = ("q_meas[1]", "q_meas[2]", "dq_meas[1]", "dq_meas[2]")
NOISE_NAMES = ("noise_q[1]", "noise_q[2]", "noise_dq[1]", "noise_dq[2]")
QUANT_NAMES = ("quantum_q[1]", "quantum_q[2]", "quantum_dq[1]", "quantum_dq[2]")
REF_OUT = (
    ("q_ref", "rad", "reference angle"),
    ("dq_ref", "rad/s", "reference angular velocity"),
    ("ddq_ref", "rad/s2", "reference angular acceleration"),
)
SIGNAL_PARAMS = (("amplitude", "sines", "amplitude of sinusoid"),
                 ("omega", "sines", "angular frequency (rad/s) of sinusoid"),
                 ("phase", "sines", "phase (rad) of sinusoid"),
                 ("step_height", "steps", "height of smoothed step"),
                 ("step_time", "steps", "time (s) of smoothed step"),
                 ("step_rise", "steps", "rise time constant tau (s, > 0) of smoothed step"))

#: The paper's plant switches (section 5.2) that the study, SSPs and campaigns set explicitly
#: on the TwoLinkArm FMU (whose own defaults are the nominal arm).
PAPER_ARM = {"mass_variation": True, "disturbance": True}

_FIELDS = {"variability", "initial", "unit", "description", "min", "max", "depends",
           "init_depends", "inert"}


def var(name: str, type: str, causality: str, start: Any = None, **fields: Any) -> dict:
    """One declared scalar variable as a plain dict (schema of
    :func:`fmu_controller.declaration.var`)."""
    unknown = set(fields) - _FIELDS
    if unknown:
        raise TypeError(f"variable {name}: unknown field(s) {sorted(unknown)}")
    return {"name": name, "type": type, "causality": causality, "start": start, **fields}


def _arm() -> list[dict]:
    p = ArmParams()
    x0 = (1.2, 0.4, 0.0, 0.0)
    init = {n: [n0] for n, n0 in zip(X_NAMES, X0_NAMES)}
    out = [
        var("u[1]", "Real", "input", 0.0, unit="N.m", description="joint 1 torque"),
        var("u[2]", "Real", "input", 0.0, unit="N.m", description="joint 2 torque"),
    ]
    for name, unit, desc in (
        ("q[1]", "rad", "joint 1 angle from the upward vertical"),
        ("q[2]", "rad", "joint 2 angle from the upward vertical (absolute)"),
        ("dq[1]", "rad/s", "joint 1 angular velocity"),
        ("dq[2]", "rad/s", "joint 2 angular velocity"),
    ):
        out.append(var(name, "Real", "output", initial="calculated", unit=unit,
                       description=desc, init_depends=init[name]))
    out += [
        var("m1", "Real", "parameter", p.m1, unit="kg", min=0.0,
            description="nominal mass at the end of link 1 (> 0)"),
        var("m2", "Real", "parameter", p.m2, unit="kg", min=0.0,
            description="nominal mass at the end of link 2 (> 0)"),
        var("l1", "Real", "parameter", p.l1, unit="m", min=0.0, description="link 1 length"),
        var("l2", "Real", "parameter", p.l2, unit="m", min=0.0, description="link 2 length"),
        var("g", "Real", "parameter", p.g, unit="m/s2", description="gravity acceleration"),
        var("mass_variation", "Boolean", "parameter", False,
            description="m_i(t) = m_i + dm_i sin(mass_freq t) (paper section 5.2; the paper's "
                        "runs set true, default false: the nominal arm)"),
        var("dm1", "Real", "parameter", p.dm1, unit="kg",
            description="mass variation amplitude of m1 (|dm1| < m1)"),
        var("dm2", "Real", "parameter", p.dm2, unit="kg",
            description="mass variation amplitude of m2 (|dm2| < m2)"),
        var("mass_freq", "Real", "parameter", p.mass_freq, unit="rad/s",
            description="angular frequency of the mass variation"),
        var("disturbance", "Boolean", "parameter", False,
            description="add d_i = d_amp_i sin(d_freq t) + d_vel_i sin(dq_i) + d_pos_i q_i "
                        "(the paper's runs set true, default false: the nominal arm)"),
        var("d_amp[1]", "Real", "parameter", p.d_amp[0], unit="N.m",
            description="disturbance amplitude, joint 1"),
        var("d_amp[2]", "Real", "parameter", p.d_amp[1], unit="N.m",
            description="disturbance amplitude, joint 2"),
        var("d_freq", "Real", "parameter", p.d_freq, unit="rad/s",
            description="disturbance angular frequency"),
        var("d_vel[1]", "Real", "parameter", p.d_vel[0], unit="N.m",
            description="disturbance coefficient of sin(dq1)"),
        var("d_vel[2]", "Real", "parameter", p.d_vel[1], unit="N.m",
            description="disturbance coefficient of sin(dq2)"),
        var("d_pos[1]", "Real", "parameter", p.d_pos[0], unit="N.m/rad",
            description="disturbance coefficient of q1 (N.m/rad)"),
        var("d_pos[2]", "Real", "parameter", p.d_pos[1], unit="N.m/rad",
            description="disturbance coefficient of q2 (N.m/rad)"),
        var("coriolis_paper", "Boolean", "parameter", p.coriolis == "paper",
            description="true: Coriolis matrix as printed in the paper; "
                        "false: the Lagrangian (energy-conserving) one"),
        var("integrator", "String", "parameter", "dp5",
            description="internal integrator: dp5 (Dormand-Prince 5th order, default) or "
                        "rk4 (classical Runge-Kutta)"),
        var("substep", "Real", "parameter", 1e-3, unit="s", min=MIN_SUBSTEP, max=MAX_SUBSTEP,
            description="largest internal step (1e-7 .. 1 s); 1e-3 suits dp5, DESIGN.md's RK4 "
                        "setting is rk4 with 1e-4"),
    ]
    for name, value, unit in zip(X0_NAMES, x0, X_UNITS):
        out.append(var(name, "Real", "parameter", value, unit=unit,
                       description=f"initial value of {name[:-4]}{name[-3:]}"))
    return out


def _reference() -> list[dict]:
    from .reference import SinusoidReference

    ref = SinusoidReference()
    p = 2
    params = []
    for attr, unit, desc in (("amplitude", "rad", "amplitude"),
                             ("omega", "rad/s", "angular frequency"),
                             ("phase", "rad", "phase"), ("offset", "rad", "offset")):
        for i in range(p):
            params.append(var(f"{attr}[{i + 1}]", "Real", "parameter", getattr(ref, attr)[i],
                              unit=unit, description=f"reference {desc}, joint {i + 1}"))
    outs = []
    for base, unit, desc in REF_OUT:
        for i in range(p):
            deps = [f"{a}[{i + 1}]" for a in ("amplitude", "omega", "phase", "offset")]
            outs.append(var(f"{base}[{i + 1}]", "Real", "output", initial="calculated",
                            unit=unit, description=f"{desc}, joint {i + 1}", init_depends=deps))
    return outs + params


def reference_names(config: dict[str, Any]) -> tuple[list[str], list[str | None], int, int]:
    """FMI names and units of a generic controller's reference inputs, from its parsed TOML:
    ``[fmu.variables] reference`` or the defaults ``x_ref[i]``, ``dx_ref[i]``, ...,
    ``d...dx_ref[i]`` (one ``d`` per derivative order, as the controller names them); and
    ``(p, n)``."""
    ctrl = dict(config.get("controller", {}))
    n, p = int(ctrl.get("n", 2)), int(ctrl.get("p", 2))
    var_ = dict(config.get("fmu", {}).get("variables", {}))
    names = list(var_.get("reference") or ["d" * o + f"x_ref[{i + 1}]" for o in range(n + 1)
                                           for i in range(p)])
    units = list(var_.get("reference_units") or [None] * len(names))
    if len(names) != (n + 1) * p or len(units) != len(names):
        raise ValueError(f"[fmu.variables] reference needs (n+1)*p = {(n + 1) * p} names "
                         f"(and as many units), got {len(names)}")
    return names, units, p, n


def signal_reference(config: dict[str, Any]):
    """The :class:`~fmu_plant.reference.SignalReference` a TOML's ``[reference]`` table
    describes (p channels, derivatives up to n); ValueError on an unknown key."""
    from .reference import SignalReference

    _, _, p, n = reference_names(config)
    ref = dict(config.get("reference", {}))
    unknown = sorted(set(ref) - {"offset"} - {a for a, _, _ in SIGNAL_PARAMS})
    if unknown:
        raise ValueError(f"[reference]: unknown key(s) {unknown}")
    return SignalReference(p, n, **ref)


def _generic_reference(config: dict[str, Any]) -> list[dict]:
    sig = signal_reference(config)
    names, units, p, n = reference_names(config)
    base_unit = units[0] if units else None
    outs = []
    for idx, name in enumerate(names):
        order, ch = divmod(idx, p)
        outs.append(var(name, "Real", "output", initial="calculated", unit=units[idx],
                        description=f"reference x_d^({order}), channel {ch + 1}"))
    params = [var(f"offset[{i + 1}]", "Real", "parameter", sig.offset[i], unit=base_unit,
                  description=f"offset of channel {i + 1}") for i in range(p)]
    counts = {"sines": sig.sines, "steps": sig.steps}
    for attr, count, desc in SIGNAL_PARAMS:
        for i in range(p):
            for m in range(counts[count]):
                params.append(var(f"{attr}[{i + 1},{m + 1}]", "Real", "parameter",
                                  getattr(sig, attr)[i][m],
                                  description=f"{desc} {m + 1}, channel {i + 1}"))
    return outs + params


def _sensor() -> list[dict]:
    out = []
    for name, unit in zip(X_NAMES, X_UNITS):
        out.append(var(name, "Real", "input", 0.0, unit=unit,
                       description=f"true {name} (from the arm)"))
    for name, src, unit in zip(MEAS_NAMES, X_NAMES, X_UNITS):
        out.append(var(name, "Real", "output", 0.0, variability="discrete", unit=unit,
                       description=f"measured {src}: noise, quantisation, delay"))
    for name, unit in zip(NOISE_NAMES, X_UNITS):
        out.append(var(name, "Real", "parameter", 0.0, unit=unit, min=0.0,
                       description="standard deviation of the Gaussian noise (>= 0)"))
    for name, unit in zip(QUANT_NAMES, X_UNITS):
        out.append(var(name, "Real", "parameter", 0.0, unit=unit, min=0.0,
                       description="quantisation step (>= 0, 0 = off)"))
    out.append(var("delay", "Integer", "parameter", 0, min=0, max=10_000,
                   description="delay in whole samples (communication steps), 0..10000"))
    out.append(var("seed", "Integer", "parameter", 0, min=0,
                   description="seed of the noise (>= 0); channel c uses "
                               "SeedSequence([seed, c])"))
    return out


#: FMU name -> (description, variables function) of the standard plant-side FMUs.
FMUS: dict[str, tuple[str, Any]] = {
    "TwoLinkArm": ((
        "Two-link robot arm (point masses, absolute angles from the upward vertical) of the "
        "IT2-AFSTC paper, eqs 30-32, with mass variation and disturbance torque; fixed-step "
        "Dormand-Prince 5 (default, parameter integrator) or RK4 with internal sub-steps over "
        "each communication step"), _arm),
    "Reference": ((
        "Sinusoidal reference trajectory and its first two derivatives per joint, "
        "q_d,i = offset_i + amplitude_i sin(omega_i t + phase_i); paper: q_d = [sin t, cos t]"),
        _reference),
    "Sensor": ((
        "Sensor of the two-link arm (beyond the paper): Gaussian noise seeded per channel, "
        "quantisation and a delay of whole samples on q and dq, between the arm and the "
        "controller"), _sensor),
}
_GENERIC_DESCRIPTION = ("Reference trajectory x_d and its derivatives up to the system order "
                        "(sinusoids with offset, sums of them, smoothed steps)")


def declare(model: str, config: dict[str, Any] | None = None) -> dict[str, Any]:
    """The declaration (plain dict) of the plant-side FMU ``model``: a name of :data:`FMUS`,
    or ``GenericReference`` with the parsed TOML ``config`` of its controller."""
    units: dict[str, dict[str, int]] = {}
    if model in FMUS:
        description, variables = FMUS[model][0], FMUS[model][1]()
    elif model == "GenericReference":
        description, variables = _GENERIC_DESCRIPTION, _generic_reference(config or {})
        units = _declared_units(config or {}, {v.get("unit") for v in variables})
    else:
        raise ValueError(f"unknown plant-side FMU {model!r}; known: {sorted(FMUS)} or "
                         "GenericReference")
    return {"model": model, "description": description, "experiment": EXPERIMENT,
            "variables": variables, "units": units, "options": dict(OPTIONS)}


def _declared_units(config: dict[str, Any], used: set) -> dict[str, dict[str, int]]:
    """The controller TOML's ``[fmu.units]`` definitions of the units in ``used`` (the
    reference's own variables name them: ``dx_ref`` in ``m/s``); the controller's reader
    checks the table itself."""
    table = dict(config.get("fmu", {}).get("units", {}) or {})
    return {str(u): {str(b): int(e) for b, e in dict(d).items()}
            for u, d in table.items() if u in used}

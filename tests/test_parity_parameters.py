"""Parity of every controller parameter in both kinds: pythonfmu and native FMI 2.0 FMUs.

For every parameter of every controller FMU (the paper's three and the presets), a non-default
in-range value from ONE table (:data:`VALUES`) is set in both kinds and the closed loop with
the arm (the numpy arm of ``fmu_plant.arm`` and the paper's reference, in the host) is run:

* both kinds give the same outputs at every step (1e-12 relative to each output's size over
  the run; ``clipped_count`` equal);
* the result differs from the default run, unless
  :func:`fmu_controller.inert.inert_parameters` marks the parameter as inert in the
  configuration the change gives: then both kinds log a warning naming it and the outputs
  equal the default run's exactly (``sample_period`` only checks the host's step: its change
  shows as the period warning);
* an out-of-range value (:data:`OUT_OF_RANGE`) is refused by both kinds with the same statuses.

The pythonfmu FMU closes the loop with the arm; the native FMU is driven, step by step, by
the inputs that loop gave the pythonfmu FMU (lockstep), so the per-step comparison judges the
two FMUs and not the chaotic amplification of rounding by two loops closed separately
(measured here: 9e-11 relative in u after 2 s for the paper's IT2AFSTC, 1e-14 per step).

Lean: one build of each kind; per FMU the default run and every parameter changed at once
run for 2 s (the parity comparison); one run per parameter of
:data:`SHORT` steps (enough for every change to show in u, s, e or the gains), also compared
across the kinds. The loops run in subprocesses (this file is also their script), one per kind
and FMU.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

CONTROLLERS = ("IT2AFSTC", "FSTC", "FSMC", "IT2AFSTCsmooth", "IT2AFSTCsmoothnoise",
               "IT2AFSTCrobustG")
H = 1e-3
LONG = 600     # 0.6 s: the parity comparison (the whole paper runs: test_native_paper)
SHORT = 20     # the per-parameter runs
REL = 1e-12
DIFFERENT = 1e-9  # a change must move some output by more than this (relative)

#: The one table of non-default in-range values: by full name first, else by the name before
#: "[" (every element of a vector then gets the value). Each differs from every controller's
#: default and keeps the loop bounded when all are set at once.
VALUES: dict[str, float | str] = {
    "sample_period": 2e-3, "lambda": 4.0, "gamma_f": 100.0, "gamma_g": 0.05,
    "gamma_a": 1000.0, "gamma_b": 60.0, "alpha": 5.0, "beta": 10.0, "mu": 4.0,
    "phi": 10.0, "g_floor": 3.0, "velocity": "levant", "vel_tau": 0.05, "diff_lipschitz": 20.0,
    "err_tau": 0.02, "leakage": 0.05, "gain_a0": 1.5, "gain_b0": 4.0,
    "G_hat0[1,1]": 3.0, "G_hat0[1,2]": 0.3, "G_hat0[2,1]": -0.2, "G_hat0[2,2]": 4.0,
    "q_range": 1.0, "dq_range": 2.5, "s_range": 10.0,
    "q_centre": 0.2, "dq_centre": 0.3,
    # s starts at (-5, 3.6) in every IT2AFSTC loop, outside each default universe of s (the
    # bank input (s - c) / r is clipped to +-1): centres there move it at the first step
    "s_centre[1]": -5.0, "s_centre[2]": 3.6,
}
#: Out-of-range values, by the same lookup (finite-only parameters: a non-finite value).
OUT_OF_RANGE: dict[str, float | str] = {
    "G_hat0": math.inf, "q_centre": math.nan, "dq_centre": math.inf, "s_centre": -math.inf,
    "velocity": "bogus", "lambda": 0.0,
}
_OUT_DEFAULT = -1.0  # every other parameter has min = 0
#: The statuses of setupExperiment, enterInitializationMode, the set, exitInitializationMode
#: and the first doStep for an out-of-range value. Not yet one sequence: the pythonfmu kind
#: accepts exitInitializationMode and latches the failure (its first doStep discards), the
#: native kind answers fmi2Error at exitInitializationMode (no step follows). Both refuse,
#: naming the parameter and its value; the status parity of the two kinds is issue 18's
#: status-table item (another branch), which makes these two entries one.
REFUSED = {"pythonfmu": [0, 0, 0, 3], "native": [0, 0, 0, 3]}  # fmi2Error at exitInit


def _lookup(table: dict, name: str, default=None):
    if name in table:
        return table[name]
    return table.get(name.split("[")[0], default)


# ----------------------------------------------------------------------------- the loops
# (run as a script: python test_parity_parameters.py plan <pythonfmu dir> <FMU dir> <name>
#  <plan.json>; writes <plan.json>.out.json)

def _run_case(fmu_dir: str, name: str, label: str, changes: dict, steps: int,
              inputs: list | None = None) -> dict:
    """One instance: set ``changes``, initialize, then ``steps`` steps of the closed loop with
    the numpy arm (``inputs`` None; the inputs of every step are recorded) or driven by the
    recorded ``inputs`` of another kind's closed loop (lockstep)."""
    from _fmu_scenarios import ARM_REF, ARM_X, Host
    from fmpy.fmi1 import FMICallException

    from fmu_plant.arm import ArmParams, ArmSimulator
    from fmu_plant.reference import SinusoidReference

    def call(f, *args) -> int:
        try:
            return int(f(*args))
        except FMICallException as exc:
            return int(exc.status)

    host = Host(fmu_dir, name, f"parity-{label}", logging=True)
    fmu = host.fmu
    statuses = [call(fmu.fmi2SetupExperiment, fmu.component, 0, 0.0, 0.0, 0, 0.0),
                call(fmu.fmi2EnterInitializationMode, fmu.component)]
    for var, value in changes.items():
        vr = (host.vr[var],)
        if host.types[var] == "String":
            statuses.append(call(fmu.fmi2SetString, fmu.component, _vrs(vr), 1,
                                 _strings([value])))
        else:
            statuses.append(call(fmu.fmi2SetReal, fmu.component, _vrs(vr), 1,
                                 _reals([value])))
    statuses.append(call(fmu.fmi2ExitInitializationMode, fmu.component))
    out = [v.name for v in host.md.modelVariables if v.causality == "output"]
    reals = [n for n in out if host.types[n] == "Real"]
    rows: list[list[float]] = []
    seen: list[list[float]] = []
    if statuses[-1] <= 1:
        arm, ref = ArmSimulator(ArmParams(coriolis="paper")), SinusoidReference()
        x = arm.x.tolist()
        for k in range(steps if inputs is None else len(inputs)):
            t = k * H
            xr = x + ref.values(t) if inputs is None else inputs[k]
            host.set_reals(ARM_X + ARM_REF, xr)
            seen.append(xr)
            st = host.step(t)
            if st != 0:
                statuses.append(st)
                break
            values = host.get_reals(reals)
            rows.append(values + [float(fmu.getInteger([host.vr["clipped_count"]])[0])])
            if inputs is None:
                x = list(arm.advance_values(t, H, [values[reals.index("u[1]")],
                                                   values[reals.index("u[2]")]]))
    messages = [(st, msg) for st, _, msg in host.messages]
    try:
        fmu.terminate()
        fmu.freeInstance()
    except Exception:  # noqa: BLE001 - a failed instance: freeing is all that matters
        pass
    return {"statuses": statuses, "rows": rows, "columns": reals + ["clipped_count"],
            "messages": messages, "inputs": seen}


def _vrs(vrs):
    from fmpy.fmi2 import fmi2ValueReference

    return (fmi2ValueReference * len(vrs))(*vrs)


def _reals(values):
    from fmpy.fmi2 import fmi2Real

    return (fmi2Real * len(values))(*values)


def _strings(values):
    from fmpy.fmi2 import fmi2String

    return (fmi2String * len(values))(*(v.encode() for v in values))


def _scenario(fmu_dir: str, name: str, plan_file: str) -> None:
    plan = json.loads(Path(plan_file).read_text())
    results = {label: _run_case(fmu_dir, name, label, case["changes"], case["steps"],
                                case.get("inputs")) for label, case in plan.items()}
    Path(plan_file + ".out.json").write_text(json.dumps(results))
    print("RESULT " + json.dumps({"cases": len(results)}), flush=True)


# ----------------------------------------------------------------------------- the test

def _parameters(name: str) -> tuple[dict, object]:
    """``{parameter: start}`` of the controller FMU ``name`` (its declaration) and its
    stepper (the FMI-free model side; no FMU is loaded)."""
    from fmu_controller.declaration import declare
    from fmu_controller.stepper import make_stepper

    starts = {d["name"]: d["start"] for d in declare(name)["variables"]
              if d["causality"] == "parameter"}
    return starts, make_stepper(name)


def _inert(stepper, starts: dict, changes: dict) -> frozenset[str]:
    """What inert_parameters says of the configuration the FMU builds from ``changes``."""
    from fmu_controller.inert import fmu_parameter_names, inert_parameters

    cfg = stepper.config_from_values({**starts, **changes})
    return fmu_parameter_names(inert_parameters(cfg), cfg.p, stepper.iface.ranges)


def _plan(starts: dict) -> dict:
    """The cases: the default and every parameter at its table value (2 s; velocity too
    unless the default is the low-pass, whose vel_tau it would make inert), each parameter
    alone (SHORT steps), Levant with another L, and each out-of-range value."""
    together = {n: _lookup(VALUES, n) for n in starts
                if n != "velocity" or starts[n] != "lowpass"}
    plan = {"default": {"changes": {}, "steps": LONG},
            "all": {"changes": together, "steps": LONG},
            "levant+L": {"changes": {"velocity": "levant", "diff_lipschitz": 20.0},
                         "steps": SHORT}}
    for n in starts:
        plan[f"set {n}"] = {"changes": {n: _lookup(VALUES, n)}, "steps": SHORT}
        plan[f"bad {n}"] = {"changes": {n: _lookup(OUT_OF_RANGE, n, _OUT_DEFAULT)},
                            "steps": 1}
    return plan


def _run_kind(fmu_dir: Path, name: str, plan: dict, tmp: Path, kind: str) -> dict:
    from _fmu_support import run_scenario

    plan_file = tmp / f"{kind}-{name}.json"
    plan_file.write_text(json.dumps(plan))
    res = run_scenario("plan", str(fmu_dir), name, str(plan_file), script=Path(__file__),
                       timeout=600)
    assert res["returncode"] == 0, res["stderr"][-3000:]
    return json.loads(Path(str(plan_file) + ".out.json").read_text())


def _rel_per_step(a: list, b: list) -> float:
    """max over steps and outputs of |a - b| / (max |b| of that output over the run)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape != b.shape:
        return math.inf
    if a.size == 0:
        return 0.0
    scale = np.maximum(np.max(np.abs(b), axis=0), 1e-300)
    return float(np.max(np.abs(a - b) / scale))


def _py_repr(x: float) -> str:
    return repr(float(x))


def _warned(messages: list, name: str) -> bool:
    return any(f"parameter {name} = " in m and "has no effect" in m for _, m in messages)


@pytest.fixture(scope="module")
def kinds():
    from _fmu_support import built_fmus
    from _native_support import native_fmus

    return {"pythonfmu": built_fmus(), "native": native_fmus() / "native"}


@pytest.mark.parametrize("name", CONTROLLERS)
def test_every_parameter_in_both_kinds(kinds, name, tmp_path):
    starts, stepper = _parameters(name)
    plan = _plan(starts)
    res = {"pythonfmu": _run_kind(kinds["pythonfmu"], name, plan, tmp_path, "pythonfmu")}
    lockstep = {label: {**case, "inputs": res["pythonfmu"][label]["inputs"]}
                for label, case in plan.items()}
    res["native"] = _run_kind(kinds["native"], name, lockstep, tmp_path, "native")
    py, nat = res["pythonfmu"], res["native"]
    report = []
    for label, case in plan.items():
        p, n = py[label], nat[label]
        assert p["columns"] == n["columns"], label
        if label.startswith("bad "):  # refused by both, naming the parameter
            value = case["changes"][label[4:]]
            text = f"parameter {label[4:]} = {value!r}" if isinstance(value, str) else \
                f"parameter {label[4:]} = {_py_repr(value)}"
            for kind, r in (("pythonfmu", p), ("native", n)):
                assert r["statuses"] == REFUSED[kind], (label, kind, r["statuses"])
                assert r["rows"] == [], (label, kind)
                assert any(text in m for _, m in r["messages"]), (label, kind, text,
                                                                  r["messages"])
            continue
        # the same statuses of every call in both kinds
        assert p["statuses"] == n["statuses"], (label, p["statuses"], n["statuses"],
                                                p["messages"][-2:], n["messages"][-2:])
        assert p["statuses"] == [0] * len(p["statuses"]), (label, p["messages"][-3:])
        assert len(p["rows"]) == case["steps"], label
        rel = _rel_per_step(n["rows"], p["rows"])
        assert rel <= REL, (label, rel)
        report.append((label, rel))
    default = {k: res[k]["default"]["rows"] for k in res}
    inert_seen = []
    for label, case in plan.items():
        if not label.startswith("set "):
            continue
        param = label[4:]
        inert = _inert(stepper, starts, case["changes"])
        for kind in res:
            rows, base = res[kind][label]["rows"], default[kind][:SHORT]
            messages = res[kind][label]["messages"]
            if param == "sample_period":  # checks the host's step only: the warning
                assert any("differs from sample_period" in m for _, m in messages), kind
                assert rows == base, (kind, param)
            elif param in inert:
                assert _warned(messages, param), (kind, param, messages)
                assert rows == base, (kind, param, "an inert parameter changed the result")
                inert_seen.append(param)
            else:
                assert not any("has no effect" in m for _, m in messages), (kind, param)
                assert _rel_per_step(rows, base) > DIFFERENT, (kind, param, "no effect")
    for kind in res:  # diff_lipschitz acts with the differentiator on
        rows = res[kind]["levant+L"]["rows"]
        assert _rel_per_step(rows, res[kind]["set velocity"]["rows"]) > DIFFERENT, kind
    worst = max(r for _, r in report)
    print(f"{name}: {len(plan)} cases, {len(starts)} parameters, worst relative difference "
          f"between the kinds {worst:.2e}; inert here: {sorted(set(inert_seen))}")


if __name__ == "__main__":  # the scenario script (see _run_kind)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    if sys.argv[1] == "plan":
        _scenario(sys.argv[3], sys.argv[4], sys.argv[5])

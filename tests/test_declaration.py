"""One declaration per FMU: both kinds render the same contract, unchanged since before it.

``tests/golden/model_descriptions.json`` holds the contracts (``_md_contract.contract``: every
variable's name, value reference, type, causality, variability, initial, unit, start, min,
max and description, the DefaultExperiment, the ModelStructure, the units) of every standard
FMU and of the example TOML's controller and reference, read from the FMUs the code *before*
the declarations built (pythonfmu FMI 2.0, native FMI 2.0 and 3.0). Today's renderings from
the declarations must equal them variable by variable, except the two standalone defaults of
TwoLinkArm (the nominal arm: ``mass_variation``, ``disturbance`` false) and the parameters
added since, last in every controller (:data:`ADDED`), so no recorded value reference moved.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest
import tomllib
from _fmu_support import EXAMPLE_TOML, GENERIC_NAME
from _md_contract import contract

from fmu_export import fmu_slaves
from fmu_export.declaration import declare, read_declaration
from fmu_export.native_build import NATIVE_FMUS, declaration_of, native_model_description

GOLDEN = json.loads((Path(__file__).parent / "golden" / "model_descriptions.json").read_text())
STANDARD = ("IT2AFSTC", "FSTC", "FSMC", "IT2AFSTCsmooth", "IT2AFSTCsmoothnoise",
            "IT2AFSTCrobustG", "TwoLinkArm", "Reference", "Sensor")
TOML = tomllib.loads(EXAMPLE_TOML.read_text())
#: The only intended changes: TwoLinkArm alone is the nominal arm (see fmu_plant.declaration).
CHANGED = {("TwoLinkArm", "mass_variation"): {"start": False},
           ("TwoLinkArm", "disturbance"): {"start": False}}
#: Parameters added to every controller FMU since the recording, in order (issue 22: the
#: low-pass of the tracking errors, the leakage that was built in before; then, for the
#: fuzzy super-twisting law only, the gains its gain systems start from).
ADDED = ("err_tau", "leakage")
ADDED_FUZZY_ST = ("gain_a0[1]", "gain_a0[2]", "gain_b0[1]", "gain_b0[2]")


def _golden(key: str) -> dict:
    want = json.loads(json.dumps(GOLDEN[key]))
    model = key.split("/")[1]
    for v in want["variables"]:
        for field, value in CHANGED.get((model, v["name"]), {}).items():
            v[field] = value
    return want


def _compare(got: dict, want: dict) -> None:
    controller = any(v["name"] == "lambda[1]" for v in want["variables"])
    fuzzy_st = any(v["name"] == "gamma_a[1]" for v in want["variables"])
    p = sum(v["name"].startswith("lambda[") for v in want["variables"])
    added = [v["name"] for v in got["variables"][len(want["variables"]):]]
    assert added == (list(ADDED) if controller else []) + (
        [n for n in ADDED_FUZZY_ST if int(n[-2]) <= p] if fuzzy_st else [])
    assert len(got["variables"]) == len(want["variables"]) + len(added)
    for g, w in zip(got["variables"], want["variables"]):
        keys = [k for k in w if k != "description" or (got["model"], w["name"]) not in CHANGED]
        assert {k: g[k] for k in keys} == {k: w[k] for k in keys}, w["name"]
    for key in ("experiment", "structure", "units", "description", "fmi"):
        assert got[key] == want[key], key


def _pythonfmu_slave(name: str):
    if name == GENERIC_NAME:
        return type(name, (fmu_slaves.GenericController,), {"fmu_config": json.dumps(TOML)})
    if name == f"{GENERIC_NAME}Reference":
        return type(name, (fmu_slaves.GenericReference,), {"fmu_config": json.dumps(TOML)})
    return getattr(fmu_slaves, name)


@pytest.mark.parametrize("name", (*STANDARD, GENERIC_NAME, f"{GENERIC_NAME}Reference"))
def test_pythonfmu_rendering_keeps_the_contract(name):
    slave = _pythonfmu_slave(name)(instance_name="decl")
    got = contract(ET.tostring(slave.to_xml()))
    got["model"] = name
    _compare(got, _golden(f"pythonfmu/{name}"))


def _native_cases():
    """Every native FMU with a recorded contract; the presets (native since this wave) keep
    the contract recorded for their pythonfmu FMU (FMI 2.0: the two kinds' contracts are the
    same, as for every FMU recorded in both)."""
    for kind, version in (("native", 2), ("native-fmi3", 3)):
        for name in (*NATIVE_FMUS, GENERIC_NAME, f"{GENERIC_NAME}Reference"):
            if f"{kind}/{name}" in GOLDEN or version == 2:
                yield kind, version, name


@pytest.mark.parametrize("kind, version, name", list(_native_cases()))
def test_native_rendering_keeps_the_contract(kind, version, name):
    config = TOML if name.startswith(GENERIC_NAME) else None
    decl = declaration_of(name, config, reference=name.endswith("Reference") and config
                          is not None)
    xml = native_model_description(decl, "{guid}", ["x.c"], {"kind": "native"}, version,
                                   model_identifier=name)
    key = f"{kind}/{name}"
    _compare(contract(xml), _golden(key if key in GOLDEN else f"pythonfmu/{name}"))


def test_the_two_kinds_recorded_one_contract():
    """What lets a native FMU without a recorded contract keep its pythonfmu one."""
    for key, value in GOLDEN.items():
        if key.startswith("native/"):
            assert value == GOLDEN["pythonfmu/" + key.split("/", 1)[1]], key


def test_declarations_are_plain_data():
    """What a model package declares is plain data (dicts, lists, tuples, numbers, strings,
    the interface dataclass): no FMI object."""
    from fmu_controller import declaration as cd
    from fmu_plant import declaration as pd

    plain = (dict, list, tuple, str, float, int, bool, type(None), cd.Interface)

    def walk(x):
        assert isinstance(x, plain), type(x)
        for y in (x.values() if isinstance(x, dict) else x if isinstance(x, list | tuple)
                  else ()):
            walk(y)

    for data in [cd.declare(n) for n in cd.FMUS] + [pd.declare(n) for n in pd.FMUS] + \
            [cd.declare("GenericController", TOML), pd.declare("GenericReference", TOML)]:
        walk(data)
        assert read_declaration(data).variables


def test_declaration_refuses_what_no_kind_could_render():
    base = {"model": "M", "description": "d", "experiment": (0.0, 1.0, 0.1)}
    cases = [
        ([{"name": "a", "type": "Real", "causality": "input", "unit": "furlong"}], "furlong"),
        ([{"name": "a", "type": "Real", "causality": "input"}] * 2, "duplicate"),
        ([{"name": "y", "type": "Real", "causality": "output", "depends": ["nope"]}], "nope"),
        ([{"name": "a", "type": "Real", "causality": "input", "colour": 1}], "colour"),
        ([{"name": "a", "type": "Float", "causality": "input"}], "type"),
    ]
    for variables, match in cases:
        with pytest.raises((ValueError, TypeError), match=match):
            read_declaration({**base, "variables": variables})


def test_every_parameter_declares_whether_it_is_inert():
    """The declaration marks exactly the parameters fmu_controller.inert names (as FMU
    parameters); the plant's, reference's and sensor's parameters all act."""
    from fmu_controller.config import paper_config
    from fmu_controller.declaration import FMUS as CONTROLLERS
    from fmu_controller.inert import fmu_parameter_names, inert_parameters

    for name in STANDARD:
        marked = {v.name for v in declare(name).variables if v.inert}
        if name in CONTROLLERS:
            cfg = paper_config(CONTROLLERS[name][0])
            ranges = "arm"
            params = {v.name for v in declare(name).variables if v.causality == "parameter"}
            inert = set(fmu_parameter_names(inert_parameters(cfg), cfg.p, ranges))
            assert marked == inert & params, name  # the other laws' gains are not declared
            assert marked, name  # e.g. vel_tau and diff_lipschitz with measured velocity
            assert all(v.causality == "parameter" for v in declare(name).variables if v.inert)
        else:
            assert marked == set(), name


def test_the_paper_runs_set_the_paper_plant_explicitly():
    """The study's SSPs and runs state the printed plant (mass variation, disturbance) rather
    than rely on the arm FMU's defaults, which are the nominal arm."""
    from cosim.study.experiments import PAPER_RUNS
    from cosim.study.paper_fmu import paper_parameters

    for run in PAPER_RUNS:
        p = paper_parameters(run)
        assert p["Arm.mass_variation"] is True and p["Arm.disturbance"] is True
        assert p["Arm.coriolis_paper"] is (run.coriolis == "paper")
        assert p["Arm.d_pos[2]"] == 0.2 and p["Arm.dm1"] == 0.5
    arm = {v.name: v.start for v in declare("TwoLinkArm").variables}
    assert arm["mass_variation"] is False and arm["disturbance"] is False
    assert arm["coriolis_paper"] is False  # the Lagrangian (energy-conserving) matrix


def _energy_drift(result, p) -> tuple[float, float]:
    import numpy as np

    from fmu_plant.arm import arm_energy

    x = np.column_stack([result[n] for n in ("q[1]", "q[2]", "dq[1]", "dq[2]")])
    assert np.all(np.isfinite(x))
    e = [arm_energy(0.0, row, p) for row in x[:: max(1, len(x) // 200)]]
    return float(np.max(np.abs(np.array(e) - e[0])) / abs(e[0])), float(np.max(np.abs(x[:, 2:])))


@pytest.mark.fmu
@pytest.mark.parametrize("kind", ("pythonfmu", "native2", "native3"))
def test_two_link_arm_runs_its_default_experiment_alone(kind):
    """u = 0, default parameters, fmpy.simulate_fmu over the FMU's DefaultExperiment: the run
    reaches the stop time with finite outputs and the nominal arm's energy kept."""
    import fmpy

    from fmu_plant.arm import ArmParams

    if kind == "pythonfmu":
        from _fmu_support import built_fmus

        fmu = built_fmus() / "TwoLinkArm.fmu"
    else:
        from _native_support import native_fmus

        fmu = native_fmus() / ("native" if kind == "native2" else "native-fmi3") / \
            "TwoLinkArm.fmu"
    de = fmpy.read_model_description(str(fmu)).defaultExperiment
    # start, stop and step from the DefaultExperiment (fmpy steps CS FMUs by output_interval)
    result = fmpy.simulate_fmu(str(fmu), output_interval=float(de.stepSize))
    stop = float(de.stopTime)
    assert stop == 20.0 and math.isclose(result["time"][-1], stop, abs_tol=1e-9)
    assert len(result) == round(stop / float(de.stepSize)) + 1
    drift, peak_rate = _energy_drift(result, ArmParams(mass_variation=False, disturbance=False))
    assert drift < 1e-6 and peak_rate < 50.0, (drift, peak_rate)

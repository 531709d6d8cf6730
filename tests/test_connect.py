"""``cosim connect`` (issue 20): an SSP from a controller, a plant, a reference and an optional
sensor FMU, connected by their variable names; ``--dry-run`` prints and writes nothing; what
does not fit exits 2 naming the FMU, the variable and what was expected."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from _fmu_support import GENERIC_NAME, built_fmus

from cosim.cli import main as cli
from cosim.engine.ssp import read_system
from cosim.study.paper_ssp import paper_connections

ROOT = Path(__file__).resolve().parents[1]
#: a user's plant with the given outputs and inputs (explicit getters: indexed names)
PLANT = textwrap.dedent('''
    from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

    class {name}(Fmi2Slave):
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.values = {{n: 0.0 for n in {outputs} + {inputs}}}
            for n in {outputs}:
                self.register_variable(Real(n, causality=Fmi2Causality.output,
                                            variability=Fmi2Variability.continuous,
                                            getter=lambda n=n: self.values[n]), nested=False)
            for n in {inputs}:
                self.register_variable(Real(n, causality=Fmi2Causality.input,
                                            variability=Fmi2Variability.continuous,
                                            getter=lambda n=n: self.values[n],
                                            setter=lambda v, n=n: self.values.__setitem__(n, v)),
                                       nested=False)

        def do_step(self, current_time, step_size):
            return True
''')


def _build_plant(folder: Path, name: str, outputs: list[str], inputs: list[str]) -> Path:
    script = folder / f"{name.lower()}.py"
    script.write_text(PLANT.format(name=name, outputs=outputs, inputs=inputs))
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", script.name, "-d", "."],
                   cwd=folder, check=True, capture_output=True, text=True, timeout=300)
    return folder / f"{name}.fmu"


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("connect")
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f",
                    str(ROOT / "examples" / "my_plant" / "pendulum.py"), "-d", str(d)],
                   check=True, capture_output=True, text=True, timeout=300)
    b = built_fmus()
    return {"IT2AFSTC": b / "IT2AFSTC.fmu", "Arm": b / "TwoLinkArm.fmu",
            "Reference": b / "Reference.fmu", "Sensor": b / "Sensor.fmu",
            "PendCtrl": b / f"{GENERIC_NAME}.fmu", "PendRef": b / f"{GENERIC_NAME}Reference.fmu",
            "Pendulum": d / "Pendulum.fmu",
            "OneChannel": _build_plant(d, "OneChannel", ["q[1]", "dq[1]"], ["u[1]"]),
            "Torque": _build_plant(d, "Torque", ["theta", "dtheta"], ["torque"]),
            "Disturbed": _build_plant(d, "Disturbed", ["theta", "dtheta"], ["tau", "d"]),
            "RefPlus": _build_plant(d, "RefPlus", ["theta_ref", "dtheta_ref", "ddtheta_ref",
                                                   "dddtheta_ref"], []),
            "Degrees": _degrees_pendulum(d)}


def _degrees_pendulum(folder: Path) -> Path:
    """The example pendulum declaring its angle in degrees (a unit the controller lacks)."""
    src = (ROOT / "examples" / "my_plant" / "pendulum.py").read_text()
    src = src.replace('"theta": ("output", 0.0, "rad"', '"theta": ("output", 0.0, "deg"')
    src = src.replace('UNITS = {"rad": {"rad": 1},', 'UNITS = {"rad": {"rad": 1}, '
                      '"deg": {"rad": 1},').replace("class Pendulum(", "class Degrees(")
    assert '"deg"' in src and "class Degrees(" in src
    (folder / "degrees.py").write_text(src)
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", "degrees.py", "-d", "."],
                   cwd=folder, check=True, capture_output=True, text=True, timeout=300)
    return folder / "Degrees.fmu"


def connect(f: dict[str, Path], controller: str, plant: str, reference: str,
            *extra: str) -> int:
    return cli(["connect", "--controller", str(f[controller]), "--plant", str(f[plant]),
                "--reference", str(f[reference]), *extra])


def _pairs(system) -> set[tuple[str, str]]:
    return {(c.start, c.end) for c in system.connections}


def test_the_paper_loop_by_name_equals_the_paper_connections(fmus, tmp_path, capsys):
    out = tmp_path / "loop.ssp"
    assert connect(fmus, "IT2AFSTC", "Arm", "Reference", "--out", str(out), "--stop-time",
                   "2", "--param", "Plant.coriolis_paper=true", "--param",
                   "Controller.lambda[1]=7") == 0
    text = capsys.readouterr().out
    assert f"wrote {out}" in text and "parameter Plant.coriolis_paper = True" in text
    system = read_system(out)
    assert list(system.components) == ["Controller", "Plant", "Reference"]
    assert _pairs(system) == {(c.start, c.end) for c in
                              paper_connections("Controller", "Plant", "Reference")}
    assert system.stop_time == 2.0
    assert system.parameters == {"Plant.coriolis_paper": True, "Controller.lambda[1]": 7.0}
    assert all(p.parent.name == "resources" for p in system.components.values())


def test_a_sensor_sits_between_plant_and_controller(fmus, tmp_path, capsys):
    out = tmp_path / "sensed.ssp"
    assert connect(fmus, "IT2AFSTC", "Arm", "Reference", "--sensor", str(fmus["Sensor"]),
                   "--out", str(out)) == 0
    pairs = _pairs(read_system(out))
    for v in ("q[1]", "q[2]", "dq[1]", "dq[2]"):
        base, idx = v.split("[")
        assert (f"Plant.{v}", f"Sensor.{v}") in pairs
        assert (f"Sensor.{base}_meas[{idx}", f"Controller.{v}") in pairs
        assert (f"Plant.{v}", f"Controller.{v}") not in pairs
    assert ("Controller.u[1]", "Plant.u[1]") in pairs and len(pairs) == 4 + 4 + 6 + 2


def test_dry_run_prints_the_connections_and_writes_nothing(fmus, tmp_path, capsys):
    out = tmp_path / "never.ssp"
    assert connect(fmus, "PendCtrl", "Pendulum", "PendRef", "--dry-run", "--out",
                   str(out)) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "system never: 3 components, 6 connections"
    for line in ("  Plant.theta -> Controller.theta  [rad]",
                 "  Reference.ddtheta_ref -> Controller.ddtheta_ref  [rad/s2]",
                 "  Controller.tau -> Plant.tau  [N.m]", "dry run: nothing written"):
        assert line in lines
    assert not out.exists() and list(tmp_path.iterdir()) == []
    assert connect(fmus, "PendCtrl", "Pendulum", "PendRef", "--dry-run") == 0  # no --out


def _error(capsys) -> str:
    err = capsys.readouterr().err
    assert err.startswith("cosim connect: error: "), err
    return err


def test_a_missing_or_broken_file_exits_2(fmus, tmp_path, capsys):
    assert cli(["connect", "--controller", str(fmus["PendCtrl"]), "--plant",
                str(tmp_path / "nope.fmu"), "--reference", str(fmus["PendRef"]),
                "--dry-run"]) == 2
    assert f"--plant {tmp_path / 'nope.fmu'}: no such file" in _error(capsys)
    junk = tmp_path / "junk.fmu"
    junk.write_text("not a zip")
    assert cli(["connect", "--controller", str(fmus["PendCtrl"]), "--plant", str(junk),
                "--reference", str(fmus["PendRef"]), "--dry-run"]) == 2
    assert f"--plant {junk}: not a readable FMU" in _error(capsys)
    assert connect(fmus, "PendCtrl", "Pendulum", "PendRef") == 2  # neither --out nor dry run
    assert "--out SYSTEM.ssp is required" in _error(capsys)


def test_a_plant_without_the_controllers_names_exits_2(fmus, capsys):
    assert connect(fmus, "PendCtrl", "Arm", "PendRef", "--dry-run") == 2
    err = _error(capsys)
    assert f"--plant {fmus['Arm']}: no output 'theta' for the controller's input 'theta'" in err
    assert "has outputs q[1], q[2], dq[1], dq[2]" in err


def test_a_channel_count_mismatch_exits_2_naming_both_counts(fmus, capsys):
    assert connect(fmus, "IT2AFSTC", "OneChannel", "Reference", "--dry-run") == 2
    err = _error(capsys)
    assert "no output 'q[2]' for the controller's input 'q[2]'" in err
    assert (f"channel count mismatch: Controller {fmus['IT2AFSTC']} has 2 channel(s) of q "
            f"(q[1], q[2]), Plant {fmus['OneChannel']} 1 (q[1])") in err


def test_a_reference_of_another_controller_exits_2(fmus, capsys):
    assert connect(fmus, "PendCtrl", "Pendulum", "Reference", "--dry-run") == 2
    err = _error(capsys)
    assert f"--reference {fmus['Reference']}: no output 'theta_ref'" in err
    assert "has outputs q_ref[1]" in err


def test_no_control_reaching_the_plant_exits_2(fmus, capsys):
    assert connect(fmus, "PendCtrl", "Torque", "PendRef", "--dry-run") == 2
    err = _error(capsys)
    assert f"--plant {fmus['Torque']}: none of its inputs (torque) is an output of the " \
           f"controller {fmus['PendCtrl']} (outputs: tau, s[1]" in err
    assert "[fmu.variables] control" in err


@pytest.mark.parametrize("param, message", [
    ("Plant.nope=1", "Plant ("),
    ("Plant.m=inf", "--param Plant.m = 'inf': must be finite"),
    ("Nobody.m=1", "no component 'Nobody' (components: Controller, Plant, Reference)"),
    ("m=1", "expected COMPONENT.VARIABLE=VALUE"),
])
def test_a_bad_param_exits_2(fmus, capsys, param, message):
    assert connect(fmus, "PendCtrl", "Pendulum", "PendRef", "--dry-run", "--param",
                   param) == 2
    err = _error(capsys)
    assert message in err
    if param == "Plant.nope=1":
        assert "has no parameter 'nope' (parameters: m, l, b, g, theta0, dtheta0)" in err


def test_a_reference_output_the_controller_lacks_exits_2(fmus, capsys):
    assert connect(fmus, "PendCtrl", "Pendulum", "RefPlus", "--dry-run") == 2
    err = _error(capsys)
    assert f"--reference {fmus['RefPlus']}: output 'dddtheta_ref' is no input of the " \
           f"controller {fmus['PendCtrl']}" in err


def test_an_open_plant_input_is_listed_and_differing_units_warned(fmus, capsys):
    assert connect(fmus, "PendCtrl", "Disturbed", "PendRef", "--dry-run") == 0
    first = capsys.readouterr()
    out = first.out
    assert first.err == ""  # the same units at both ends: no warning
    assert "open: Plant.d is connected to nothing (keeps its start value)" in out
    assert "open: Plant.tau" not in out
    assert connect(fmus, "PendCtrl", "Degrees", "PendRef", "--dry-run") == 0
    captured = capsys.readouterr()
    assert "  Plant.theta -> Controller.theta  [deg]" in captured.out
    assert "cosim connect: warning: Plant.theta [deg] -> Controller.theta [rad]: the units " \
           "differ" in captured.err


def test_the_default_system_name_is_made_of_the_file_name(fmus, tmp_path, capsys):
    out = tmp_path / "my system ü.ssp"
    assert connect(fmus, "PendCtrl", "Pendulum", "PendRef", "--out", str(out)) == 0
    assert read_system(out).name == "my_system__"
    assert connect(fmus, "PendCtrl", "Pendulum", "PendRef", "--dry-run", "--name",
                   "a b") == 2
    assert "--name 'a b'" in _error(capsys)

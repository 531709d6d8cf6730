"""The one reader of a controller TOML (issue 18): the three readers agree, presets with
overrides, the sizing rules, errors naming key and range, zero rates, user units (issue 20).

Pure-Python tests take milliseconds; one pythonfmu build of a preset TOML (controller and
reference, about 10 s) checks the FMUs made from it.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest
import tomllib

from fmu_controller.config import PAPER_RUN_NAMES, PRESET_NAMES, config_from_dict, paper_config
from fmu_controller.controllers import make_controller
from fmu_controller.declaration import interface_from_config as _interface_from_config
from fmu_controller.declaration import validate_generic_config
from fmu_controller.sizing import round_1sig
from fmu_controller.toml_config import load_controller_toml, read_controller_toml
from fmu_export.model_description import UNIT_DEFINITIONS
from fmu_plant.declaration import reference_names

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.toml")) + [
    ROOT / "examples" / "my_plant" / "controller.toml",  # the tutorial's (README)
    ROOT / "examples" / "my_plant" / "fstc.toml",  # its baseline for tune.toml
    ROOT / "examples" / "two_mass" / "controller.toml",
    ROOT / "examples" / "two_mass" / "fstc.toml"] + [  # the plants' tuning starts and results
    ROOT / "examples" / plant / name for plant, names in (
        ("my_plant", ("tune_start.toml", "tuned.toml", "fstc_tuned.toml")),
        ("two_mass", ("tune_start.toml", "stage1.toml", "tuned.toml", "fstc_tuned.toml")))
    for name in names] + sorted(
    # the arm's tuning starts and results
    p for p in (ROOT / "cosim" / "specs").glob("*.toml") if "[controller]" in p.read_text())
HALF_PI = math.pi / 2


def _readme_tomls() -> list[str]:
    text = (ROOT / "README.md").read_text()
    section = text.split("### A controller for another system")[1].split("\n### ")[0]
    return re.findall(r"```toml\n(.*?)```", section, re.S)


def _readme_preset_toml() -> str:
    text, = [t for t in _readme_tomls() if 'preset = "IT2AFSTCsmooth"' in t]
    return text


def _tomls() -> dict[str, dict]:
    out = {(f.name if f.parent.name in ("examples", "specs") else f"{f.parent.name}/{f.name}"):
           tomllib.loads(f.read_text()) for f in EXAMPLES}
    out.update({f"readme-{i}": tomllib.loads(t) for i, t in enumerate(_readme_tomls())})
    out.update({f"preset-{n}": {"controller": {"preset": n.replace("-", "")}}
                for n in PAPER_RUN_NAMES + PRESET_NAMES})
    out["p3-defaults"] = {"controller": {"n": 1, "p": 3, "lam": [1.0] * 3, "gamma_f": [1.0] * 3,
                                         "gamma_g": [[0.01 * (i == j) for j in range(3)]
                                                     for i in range(3)],
                                         "gamma_a": [0.0] * 3, "gamma_b": [1.0] * 3,
                                         "g_hat0": [[float(i == j) for j in range(3)]
                                                    for i in range(3)],
                                         "state_radius": [1.0] * 3, "s_radius": [1.0] * 3}}
    out["n3-named"] = {"fmu": {"variables": {
        "reference": ["r", "dr", "ddr", "dddr"], "reference_units": ["m", "m/s", "m/s2", None]}},
        "controller": {**out["third_order_it2afstc.toml"]["controller"]}}
    return out


TOMLS = _tomls()


@pytest.mark.parametrize("key", sorted(TOMLS))
def test_the_three_readers_agree(key):
    toml = TOMLS[key]
    read = read_controller_toml(toml)
    cfg = config_from_dict(dict(toml["controller"]))
    assert cfg == read.config
    iface = _interface_from_config(toml, cfg.n, cfg.p, cfg.k)
    assert (iface.state, iface.reference, iface.control, iface.state_units,
            iface.reference_units, iface.control_unit) == (
        read.interface.state, read.reference, read.interface.control,
        read.interface.state_units, read.reference_units, read.interface.control_unit)
    # the reference FMU's reader (fmu_plant borrows nothing from the controller: held here)
    names, units, p, n = reference_names(toml)
    assert (tuple(names), tuple(units), p, n) == (read.reference, read.reference_units,
                                                  cfg.p, cfg.n)


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_the_reference_declares_the_units_of_the_toml(path):
    """The reference FMU of every example TOML declares each unit its variables name: the
    predefined ones by name, those of ``[fmu.units]`` (the two carts' m/s) with their
    exponents, as the controller does."""
    from fmu_export.declaration import declare

    toml = tomllib.loads(path.read_text())
    ref = declare("GenericReference", toml)  # refuses a unit neither predefined nor declared
    ctrl = declare("GenericController", toml)
    used = {v.unit for v in ref.variables} - {None}
    assert used - set(UNIT_DEFINITIONS) == set(ref.units)
    assert all(ref.units[u] == ctrl.units[u] for u in ref.units)
    if path.parent.name == "two_mass":
        assert ref.units["m/s"] == {"m": 1, "s": -1}


def test_the_reader_is_pure():
    code = ("import sys, fmu_controller.toml_config, fmu_controller.sizing\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in "
            "('fmu_export', 'pythonfmu', 'fmpy', 'cosim', 'fmu_plant'))\n"
            "print(bad)")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, check=True).stdout.strip()
    assert out == "[]"


@pytest.mark.parametrize("name", PAPER_RUN_NAMES + PRESET_NAMES)
def test_a_preset_by_either_name_is_its_configuration(name):
    for spelling in (name, name.replace("-", "")):
        assert config_from_dict({"preset": spelling}) == paper_config(name)
    over = config_from_dict({"preset": name, "lam": [3.0, 4.0], "u_max": 20.0})
    assert over == paper_config(name).replace(lam=(3.0, 4.0), u_max=20.0)


def test_the_sizing_rules_give_the_presets_from_the_papers_figures():
    paper = {"error_band": 0.01, "sample_period": 1e-3, "state_scale": [HALF_PI] * 4}
    assert config_from_dict({"preset": "IT2AFSTCsmooth", "sizing": paper}) == paper_config(
        "IT2-AFSTC-smooth")
    noise = {**paper, "velocity_noise": 1e-3}
    assert config_from_dict({"preset": "IT2AFSTCsmoothnoise", "sizing": noise}) == paper_config(
        "IT2-AFSTC-smooth-noise")
    robust = {**paper, "input_gain_min": 1.0}
    assert config_from_dict({"preset": "IT2AFSTCrobustG", "sizing": robust}) == paper_config(
        "IT2-AFSTC-robust-G")


def test_the_sizing_rules_on_another_plant():
    c = load_controller_toml(ROOT / "examples" / "pendulum_smooth.toml").config
    assert c.s_radius == pytest.approx((4.0 * 0.01,)) and c.phi == pytest.approx((0.8,))
    assert c.vel_tau == round_1sig(1 / 64) == 0.02 and c.velocity == "lowpass"
    assert c.state_radius == (HALF_PI, 3.0) and c.k == 1 and c.gamma_a == (500.0,)
    base = {"preset": "IT2AFSTCrobustG", "lam": [2.0, 8.0]}
    c = config_from_dict({**base, "sizing": {"error_band": 0.1, "input_gain_min": 0.6,
                                             "sample_period": 1e-3}})
    assert c.s_radius == pytest.approx((0.2, 0.2)) and c.phi == pytest.approx((4.0, 4.0))
    assert c.g_floor == pytest.approx(0.3) and c.vel_tau == paper_config("IT2-AFSTC").vel_tau
    c = config_from_dict({"preset": "IT2AFSTCsmoothnoise", "gamma_b": [100.0, 40.0],
                          "sizing": {"velocity_noise": 2e-3}})
    assert c.gamma_b == pytest.approx((12.5, 5.0))
    # options a preset does not use are not switched on by sizing
    c = config_from_dict({"preset": "IT2-AFSTC", "sizing": {"error_band": 0.02,
                                                            "input_gain_min": 1.0}})
    assert c.phi is None and c.g_floor == 0.0 and c.s_radius == pytest.approx((0.1, 0.1))


def test_round_1sig():
    assert [round_1sig(x) for x in (0.0104, 0.0156, 0.36, 7.4, 0.02, 96.0)] == [
        0.01, 0.02, 0.4, 7.0, 0.02, 100.0]


_PEND = TOMLS["pendulum_it2afstc.toml"]
_BAD = [
    ({"controller": {"preset": "IT2AFSTCfast"}}, r"preset: expected one of \[.*IT2AFSTCsmooth"),
    ({"controller": {"preset": "FSTC", "lamda": [1, 2]}}, r"unknown field\(s\) \['lamda'\]"),
    ({"controller": {"preset": "FSTC", "sizing": {"band": 1}}},
     r"\[controller.sizing\]: unknown key\(s\) \['band'\]; allowed: \['error_band'"),
    ({"controller": {"preset": "FSTC", "sizing": {"error_band": 0}}},
     r"\[controller.sizing\] error_band: expected a number > 0"),
    ({"controller": {"preset": "FSTC", "sizing": {"state_scale": [1.0]}}},
     r"state_scale: expected n\*p = 4 numbers > 0"),
    ({"controller": {"preset": "IT2AFSTCsmooth", "sizing": {"sample_period": 0.005}}},
     r"sample_period: expected a number in \(0, vel_tau / 5 = 0.002\] s"),
    ({"controller": {"preset": "FSTC", "s_radius": [1, 1], "sizing": {"error_band": 0.1}}},
     r"\['s_radius'\] given and sized"),
    ({"controller": {"preset": "IT2AFSTCsmooth", "p": 1, "lam": [4.0]}},
     r"sized for n, p, k = \(2, 2, 2\).*\['g_hat0', 'gamma_a', 'gamma_b', 'gamma_f'"),
    ({"controller": {"gamma_g": [[0.1, -0.1], [0.0, 0.1]]}}, r"gamma_g: expected numbers >= 0"),
    ({**_PEND, "plant": {}}, r"unknown table\(s\) \['plant'\]; allowed: \['fmu'"),
    ({**_PEND, "fmu": {"nmae": "X"}}, r"\[fmu\]: unknown key\(s\) \['nmae'\]"),
    ({**_PEND, "fmu": {"variables": {"states": ["a", "b"]}}},
     r"\[fmu.variables\]: unknown key\(s\) \['states'\]"),
    ({**_PEND, "fmu": {"variables": {"state": ["a"]}}}, r"state needs n\*p = 2 names, got 1"),
    ({**_PEND, "fmu": {"variables": {"state_units": ["rad"]}}},
     r"state_units: expected 2 unit names"),
    ({**_PEND, "fmu": {"units": {"V": {"kg": 1, "amp": -1}}}},
     r"\[fmu.units\] V: expected a table of integer exponents of \['kg'"),
    ({"fmu": {}}, r"needs a \[controller\] table"),
]


@pytest.mark.parametrize("toml, message", _BAD, ids=[m[:30] for _, m in _BAD])
def test_errors_name_the_key_and_the_allowed_values(toml, message):
    with pytest.raises(ValueError, match=message):
        read_controller_toml(toml)


def test_errors_name_the_file(tmp_path):
    f = tmp_path / "my.toml"
    f.write_text('[controller]\npreset = "FSMC"\nmu = [1.0, -2.0]\n')
    with pytest.raises(ValueError, match=rf"^{re.escape(str(f))}: mu: expected 2 numbers >= 0"):
        load_controller_toml(f)
    f.write_text("[controller\n")
    with pytest.raises(ValueError, match=rf"^{re.escape(str(f))}: not valid TOML"):
        load_controller_toml(f)
    proc = subprocess.run([sys.executable, str(ROOT / "build_fmus.py"), "--out", str(tmp_path),
                           "--config", str(f), "--name", "X"], cwd=ROOT, capture_output=True,
                          text=True)
    assert proc.returncode == 2 and f"{f}: not valid TOML" in proc.stderr, proc.stderr


def test_zero_rates_do_not_adapt():
    cfg = config_from_dict({"gamma_g": [[0.005, 0.0], [0.0, 0.004]], "gamma_b": [0.0, 120.0],
                            "gamma_f": [130.0, 0.0]})
    ctrl = make_controller(cfg)
    g0, f0, gains0 = ctrl.theta_g.copy(), ctrl.theta_f.copy(), ctrl.theta_gains.copy()
    x = np.array([1.2, 0.4, 0.0, 0.0])
    for k in range(200):
        t = k * 1e-3
        ctrl.step(t, x, np.array([math.sin(t), math.cos(t), math.cos(t), -math.sin(t),
                                  -math.sin(t), -math.cos(t)]))
    g, f, gains = ctrl.theta_g, ctrl.theta_f, ctrl.theta_gains
    # rows of theta_g in (i, j) order: 1 and 2 are the couplings G_12, G_21
    assert np.array_equal(g[[1, 2]], g0[[1, 2]]) and not np.array_equal(g[[0, 3]], g0[[0, 3]])
    assert np.array_equal(f[1], f0[1]) and not np.array_equal(f[0], f0[0])
    b1 = 2  # rows a_1, a_2, b_1, b_2
    assert np.array_equal(gains[b1], gains0[b1]) and not np.array_equal(gains[3], gains0[3])


def _md(fmu: Path) -> ET.Element:
    with zipfile.ZipFile(fmu) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


def test_a_preset_toml_with_user_units_builds_and_runs(tmp_path):
    """The README's preset TOML plus a unit of [fmu.units] (the README's V), built by the
    command line as a user types it; the FMU equals its configuration in-process."""
    text = _readme_preset_toml()
    text = text.replace('control = ["tau"]', 'control = ["tau"]\ncontrol_unit = "V"\n'
                        'reference_units = ["rad", "rad/s", "rad/s2"]\n\n'
                        '[fmu.units]\nV = { kg = 1, m = 2, s = -3, A = -1 }')
    my = tmp_path / "my.toml"
    my.write_text(text)
    validate_generic_config(tomllib.loads(text), UNIT_DEFINITIONS)
    proc = subprocess.run([sys.executable, str(ROOT / "build_fmus.py"), "--config", "my.toml",
                           "--name", "X", "--out", "dist"], cwd=tmp_path, capture_output=True,
                          text=True)
    assert proc.returncode == 0, proc.stderr
    md = _md(tmp_path / "dist" / "X.fmu")
    v = {e.get("name"): e for e in md.iter("ScalarVariable")}
    assert v["tau"].find("Real").get("unit") == "V"
    unit = md.find("UnitDefinitions/Unit[@name='V']/BaseUnit")
    assert unit is not None and unit.attrib == {"kg": "1", "m": "2", "s": "-3", "A": "-1"}
    assert float(v["phi[1]"].find("Real").get("start")) == pytest.approx(0.8)
    assert float(v["vel_tau"].find("Real").get("start")) == 0.02
    assert v["velocity"].find("String").get("start") == "lowpass"
    ref = {e.get("name") for e in _md(tmp_path / "dist" / "XReference.fmu").iter(
        "ScalarVariable")}
    assert {"theta_ref", "dtheta_ref", "ddtheta_ref"} <= ref
    out = subprocess.run([sys.executable, str(ROOT / "tests" / "_fmu_scenarios.py"), "generic",
                          str(tmp_path / "dist"), "X", str(my), "500"], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    res = json.loads([ln for ln in out.stdout.splitlines() if ln.startswith("RESULT ")][-1][7:])
    assert res["max_diff"] == 0.0, (res, out.stderr[-2000:])


def test_the_readme_preset_toml_is_the_example_file():
    readme = read_controller_toml(tomllib.loads(_readme_preset_toml()))
    example = load_controller_toml(ROOT / "examples" / "pendulum_smooth.toml")
    assert readme.config == example.config.replace(name=readme.config.name)
    assert readme.interface.state == example.interface.state
    assert readme.reference == example.reference


_NATIVE_TOML = """
[fmu]
name = "PendPaper"

[fmu.variables]
state = ["theta", "dtheta"]
reference = ["theta_ref", "dtheta_ref", "ddtheta_ref"]
control = ["tau"]
control_unit = "V"

[fmu.units]
V = { kg = 1, m = 2, s = -3, A = -1 }

[controller]
preset = "IT2-AFSTC"
p = 1
lam = [4.0]
gamma_f = [100.0]
gamma_g = [[0.0]]
gamma_a = [2000.0]
gamma_b = [150.0]
g_hat0 = [[4.0]]

[controller.sizing]
error_band = 0.05
state_scale = [1.5707963267948966, 3.0]
"""


def test_a_paper_preset_toml_with_user_units_builds_native(tmp_path):
    """--native (options of the paper only): a preset, sizing, a zero rate (G-hat not adapted)
    and a user unit; the FMI 2.0 FMU steps as the numpy controller of the same TOML."""
    my = tmp_path / "nat.toml"
    my.write_text(_NATIVE_TOML)
    proc = subprocess.run([sys.executable, str(ROOT / "build_fmus.py"), "--native", "--config",
                           "nat.toml", "--fmi", "2", "--no-reference", "--out", "dist"],
                          cwd=tmp_path, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    fmu = tmp_path / "dist" / "native" / "PendPaper.fmu"
    unit = _md(fmu).find("UnitDefinitions/Unit[@name='V']/BaseUnit")
    assert unit is not None and unit.attrib == {"kg": "1", "m": "2", "s": "-3", "A": "-1"}
    out = subprocess.run([sys.executable, str(ROOT / "tests" / "_fmu_scenarios.py"), "generic",
                          str(fmu.parent), "PendPaper", str(my), "1000"], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    res = json.loads([ln for ln in out.stdout.splitlines() if ln.startswith("RESULT ")][-1][7:])
    assert res["max_diff"] <= 1e-11 and res["final_error"] < 0.05, (res, out.stderr[-2000:])

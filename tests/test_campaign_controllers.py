"""The controller axis of an SSP system (issue 20): ``[controllers]`` swaps the FMU of the SSP's
controller component per run; the table and report name the controllers and take units, names
and channel counts from the model descriptions. Runs of 0.3 s through the console script."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from _fmu_support import built_fmus

from cosim.campaign.execute import prepare
from cosim.campaign.spec import CampaignError, load_spec
from cosim.campaign.table import read_table
from cosim.engine.ssp import SSPError, read_system, replace_component

COSIM = str(Path(sys.executable).with_name("cosim"))

SPEC = """
[campaign]
name = "axis"
seed = 3
samples = 1
stop_time = 0.3
step = 1e-3
ss_start = 0.1

[system]
ssp = "loop dir/loop.ssp"
{extra_system}

[controllers]
AF = "fmus/IT2AFSTC.fmu"
ST = "fmus/FSTC.fmu"

[fixed]
"Arm.q0[1]" = 0.4

[metrics]
error = [{error}]
control = ["Controller.u[1]", "Controller.u[2]"]
state = ["Arm.q[1]", "Arm.q[2]"]
sampled = ["Controller"]
"""
E = '"Controller.e[1]", "Controller.e[2]"'


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    """A user's folder: the FMUs under fmus/, the paper loop with IT2AFSTC as an SSP."""
    from cosim.study.paper_ssp import write_paper_ssp

    d = tmp_path_factory.mktemp("axis")
    (d / "fmus").mkdir()
    for n in ("IT2AFSTC", "FSTC", "TwoLinkArm", "Reference", "PendulumIT2AFSTC"):
        shutil.copy(built_fmus() / f"{n}.fmu", d / "fmus")
    (d / "loop dir").mkdir()
    f = d / "fmus"
    write_paper_ssp(d / "loop dir" / "loop.ssp", f / "IT2AFSTC.fmu", f / "TwoLinkArm.fmu",
                    f / "Reference.fmu", {"Arm.coriolis_paper": True}, stop_time=0.3)
    return d


def _spec(folder: Path, name: str, extra_system: str = "", error: str = E) -> Path:
    p = folder / name
    p.write_text(SPEC.format(extra_system=extra_system, error=error))
    return p


def test_sweep_compares_controllers_on_an_ssp_system(folder):
    _spec(folder, "axis.toml")
    proc = subprocess.run([COSIM, "sweep", "axis.toml", "--out", "out", "--workers", "1",
                           "--quiet"], cwd=folder, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    rows = read_table(folder / "out" / "results.csv")
    assert [r["controller"] for r in rows] == ["AF", "ST"]
    assert all(r["status"] in ("bounded", "unbounded") and r["steps"] == 300 for r in rows)
    # the swapped FSTC is another controller: other torques, other errors
    assert rows[0]["chattering_ss[1]"] != rows[1]["chattering_ss[1]"]
    assert rows[0]["rms_e_ss"] != rows[1]["rms_e_ss"]
    meta = json.loads((folder / "out" / "campaign.json").read_text())
    assert meta["channels"]["error_units"] == ["rad", "rad"]
    assert meta["channels"]["control_units"] == ["N.m", "N.m"]
    assert meta["channels"]["models"] == {"AF": "IT2AFSTC", "ST": "FSTC"}
    report = (folder / "out" / "report.md").read_text()
    assert "| AF | 1 |" in report and "| ST | 1 |" in report
    assert "RMS e_ss median (rad)" in report and "chattering p95 (N.m)" in report
    assert "2 error channel(s) (Controller.e[1], Controller.e[2])" in report
    assert "ssp" not in {r["controller"] for r in rows}


def test_units_and_names_come_from_the_model_descriptions(folder):
    spec = load_spec(_spec(folder, "s.toml", error='"Controller.s[1]", "Controller.s[2]"'))
    prepare(spec, build=False)
    assert spec.channels["error"] == ["Controller.s[1]", "Controller.s[2]"]
    assert spec.channels["error_units"] == ["rad/s", "rad/s"]


def test_replace_component_keeps_what_the_new_fmu_has(folder):
    sysm = read_system(folder / "loop dir" / "loop.ssp")
    assert "Controller.gamma_a[1]" in sysm.parameters
    new, dropped = replace_component(sysm, "Controller", folder / "fmus" / "FSTC.fmu")
    assert new.components["Controller"].name == "FSTC.fmu"
    assert "Controller.gamma_a[1]" in dropped and "Controller.gamma_a[1]" not in new.parameters
    assert new.parameters["Controller.lambda[1]"] == sysm.parameters["Controller.lambda[1]"]
    assert new.parameters["Arm.coriolis_paper"] is True
    assert sysm.components["Controller"].name == "Controller.fmu"  # the original is untouched
    with pytest.raises(SSPError, match=r"PendulumIT2AFSTC.fmu has no variable 'q_ref\[1\]'"):
        replace_component(sysm, "Controller", folder / "fmus" / "PendulumIT2AFSTC.fmu")


def test_a_missing_controller_component_is_named(folder):
    spec = load_spec(_spec(folder, "c.toml", extra_system='controller_component = "Ctrl"'))
    with pytest.raises(CampaignError, match="no component 'Ctrl'.*controller_component"):
        prepare(spec, build=False)
    bad = folder / "bad.toml"
    bad.write_text(SPEC.format(extra_system="", error=E).replace("fmus/FSTC.fmu",
                                                                  "fmus/NoSuch.fmu"))
    with pytest.raises(CampaignError, match=r"bad.toml: controller ST: FMU .*NoSuch.fmu "
                                            "not found"):
        load_spec(bad)

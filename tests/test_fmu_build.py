"""FMU build: fmpy validate, fmutool -check, model description, archive, reproducibility."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest
from _fmu_support import EXAMPLE_TOML, GENERIC_NAME, ROOT, STANDARD, built_fmus

pytestmark = pytest.mark.fmu
ALL = (*STANDARD, GENERIC_NAME)
VENV_BIN = Path(sys.executable).parent


def _md(name: str) -> ET.Element:
    with zipfile.ZipFile(built_fmus() / f"{name}.fmu") as zf:
        return ET.fromstring(zf.read("modelDescription.xml"))


@pytest.mark.parametrize("name", ALL)
def test_fmpy_validate_reports_no_problem(name):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(built_fmus() / f"{name}.fmu")) == []


@pytest.mark.parametrize("name", ALL)
def test_fmutool_check_passes(name):
    exe = VENV_BIN / "fmutool"
    proc = subprocess.run([str(exe), "-input", str(built_fmus() / f"{name}.fmu"), "-check"],
                          capture_output=True, text=True, timeout=120)
    text = proc.stdout + proc.stderr
    assert proc.returncode == 0, text
    assert "compliant with FMI-2.0" in text, text
    assert "No semantic error" in text, text
    assert "ERROR" not in text and "WARNING" not in text, text


def _vars(md: ET.Element) -> dict[str, ET.Element]:
    return {sv.get("name"): sv for sv in md.find("ModelVariables")}


def test_controller_model_description():
    md = _md("IT2AFSTC")
    cs = md.find("CoSimulation")
    assert cs.get("canGetAndSetFMUstate") == "true"
    assert cs.get("canSerializeFMUstate") == "true"
    assert cs.get("modelIdentifier") == "IT2AFSTC"
    assert md.get("variableNamingConvention") == "structured"
    assert md.get("generationDateAndTime") is None
    de = md.find("DefaultExperiment")
    assert float(de.get("stepSize")) == 1e-3 and float(de.get("stopTime")) == 20.0
    units = {u.get("name") for u in md.find("UnitDefinitions")}
    assert {"rad", "rad/s", "rad/s2", "N.m", "1/s"} <= units
    v = _vars(md)
    for name in ("q[1]", "q[2]", "dq[1]", "dq[2]", "q_ref[1]", "dq_ref[2]", "ddq_ref[1]"):
        assert v[name].get("causality") == "input"
    assert v["q[1]"].find("Real").get("unit") == "rad"
    assert v["dq[2]"].find("Real").get("unit") == "rad/s"
    assert v["ddq_ref[2]"].find("Real").get("unit") == "rad/s2"
    assert v["u[1]"].find("Real").get("unit") == "N.m"
    for name in ("u[1]", "u[2]", "s[1]", "e[2]", "gain_a[1]", "gain_b[2]", "sigma_min_G"):
        assert v[name].get("causality") == "output"
        assert v[name].get("variability") == "discrete"
    assert v["clipped_count"].find("Integer") is not None
    assert v["clipped_count"].get("variability") == "discrete"
    for name in ("lambda[1]", "lambda[2]", "gamma_f[1]", "gamma_g[1,2]", "gamma_a[2]",
                 "gamma_b[1]", "G_hat0[2,2]", "q_range", "dq_range", "s_range"):
        assert v[name].get("causality") == "parameter"
        assert v[name].get("variability") == "fixed"
        assert v[name].get("description")
    assert float(v["lambda[2]"].find("Real").get("start")) == 6.0
    assert float(v["G_hat0[2,2]"].find("Real").get("start")) == 6.0
    # every variable has a description; outputs declare their (empty) dependencies
    assert all(sv.get("description") for sv in md.find("ModelVariables"))
    outs = md.find("ModelStructure").find("Outputs")
    assert len(outs) == sum(1 for sv in md.find("ModelVariables")
                            if sv.get("causality") == "output")
    assert all(u.get("dependencies") == "" for u in outs)
    build = md.find("VendorAnnotations").find("Tool").find("Build")
    import numpy

    assert build.get("numpy") == numpy.__version__
    assert build.get("python") == ".".join(map(str, sys.version_info[:3]))


def test_baseline_parameters_match_their_reaching_law():
    fstc, fsmc = _vars(_md("FSTC")), _vars(_md("FSMC"))
    assert "alpha[1]" in fstc and "beta[2]" in fstc and "gamma_a[1]" not in fstc
    assert "mu[2]" in fsmc and "alpha[1]" not in fsmc
    assert float(fsmc["mu[1]"].find("Real").get("start")) == 2.5


def test_plant_and_reference_model_descriptions():
    arm = _md("TwoLinkArm")
    v = _vars(arm)
    for name in ("m1", "m2", "l1", "l2", "g", "mass_variation", "dm1", "dm2", "disturbance",
                 "d_amp[1]", "d_amp[2]", "d_freq", "coriolis_paper", "substep",
                 "integrator", "q0[1]", "q0[2]", "dq0[1]", "dq0[2]"):
        assert v[name].get("causality") == "parameter", name
    assert v["coriolis_paper"].find("Boolean").get("start") == "false"
    assert v["integrator"].find("String").get("start") == "dp5"
    assert v["substep"].find("Real").get("start") == "0.001"
    assert v["u[1]"].find("Real").get("unit") == "N.m"
    assert v["q[1]"].get("initial") == "calculated"
    init = arm.find("ModelStructure").find("InitialUnknowns")
    assert len(init) == 4
    ref = _vars(_md("Reference"))
    for name in ("amplitude[1]", "omega[2]", "phase[2]", "offset[1]"):
        assert ref[name].get("causality") == "parameter"
    assert abs(float(ref["phase[2]"].find("Real").get("start")) - 1.5707963267948966) < 1e-15
    for name in ("q_ref[1]", "dq_ref[2]", "ddq_ref[1]"):
        assert ref[name].get("causality") == "output"


def test_generic_model_description_uses_toml_names():
    v = _vars(_md(GENERIC_NAME))
    for name in ("theta", "dtheta", "theta_ref", "dtheta_ref", "ddtheta_ref"):
        assert v[name].get("causality") == "input"
    assert v["tau"].get("causality") == "output"
    assert v["tau"].find("Real").get("unit") == "N.m"
    for name in ("lambda[1]", "gamma_g[1,1]", "state_range[2]", "s_range[1]", "G_hat0[1,1]"):
        assert v[name].get("causality") == "parameter"
    assert float(v["G_hat0[1,1]"].find("Real").get("start")) == 4.0


@pytest.mark.parametrize("name", ALL)
def test_archive_is_compressed_self_contained_and_unique(name):
    with zipfile.ZipFile(built_fmus() / f"{name}.fmu") as zf:
        infos = zf.infolist()
        names = [i.filename for i in infos]
        slavemodule = zf.read("resources/slavemodule.txt").decode().strip()
    assert all(i.compress_type == zipfile.ZIP_DEFLATED for i in infos)
    assert all(i.date_time == (1980, 1, 1, 0, 0, 0) for i in infos)
    assert f"binaries/linux64/{name}.so" in names
    assert "resources/pythonfmu/fmi2slave.py" in names  # pythonfmu itself is shipped
    assert slavemodule.startswith(f"{name}_") and slavemodule.endswith("_slave")
    unique = slavemodule[: -len("_slave")]
    assert f"resources/{unique}/__init__.py" in names
    assert f"resources/{unique}/fmu_export/pythonfmu_adapter.py" in names
    assert f"resources/{unique}/build_info.json" in names
    if name in ("TwoLinkArm", "Reference"):  # the plant borrows nothing from the controller
        assert not any(n.startswith(f"resources/{unique}/fmu_controller/") for n in names)
    assert not any("__pycache__" in n for n in names)
    assert not any(n.startswith("resources/fmu_") for n in names)  # nothing under shared names


def test_unique_package_names_differ_between_fmus():
    mods = set()
    for name in ALL:
        with zipfile.ZipFile(built_fmus() / f"{name}.fmu") as zf:
            mods.add(zf.read("resources/slavemodule.txt").decode().strip())
    assert len(mods) == len(ALL)


def test_build_is_reproducible(tmp_path):
    out = tmp_path / "again"
    subprocess.run([sys.executable, str(ROOT / "build_fmus.py"), "--out", str(out),
                    "--only", "IT2AFSTC", "TwoLinkArm"], check=True, cwd=ROOT,
                   capture_output=True)
    for name in ("IT2AFSTC", "TwoLinkArm"):
        assert (out / f"{name}.fmu").read_bytes() == (built_fmus() / f"{name}.fmu").read_bytes()


def test_bad_toml_is_reported(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(EXAMPLE_TOML.read_text().replace('control = ["tau"]',
                                                    'control = ["tau", "tau2"]'))
    proc = subprocess.run([sys.executable, str(ROOT / "build_fmus.py"), "--out",
                           str(tmp_path), "--config", str(bad), "--name", "Bad"],
                          cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 2
    assert "control needs k = 1 names" in proc.stderr
    assert not (tmp_path / "Bad.fmu").exists()


def _fake_fmu(path: Path, build: dict[str, str] | None) -> None:
    """An archive whose modelDescription carries ``build`` as the project's build record."""
    tool = "" if build is None else (
        '<VendorAnnotations><Tool name="it2afstc-fmu"><Build ' +
        " ".join(f'{k}="{v}"' for k, v in build.items()) + "/></Tool></VendorAnnotations>")
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("modelDescription.xml", f'<fmiModelDescription fmiVersion="2.0">{tool}'
                                           "</fmiModelDescription>")


def test_campaigns_rebuild_stale_standard_fmus_as_cosim_paper_does(tmp_path, monkeypatch):
    """One staleness rule (``outdated``) and one build entry (``ensure_built``, a child
    process): a campaign rebuilds a missing or stale pythonfmu build of this project; a
    native FMU or someone else's FMU under a standard name is left as it is."""
    from cosim.campaign.values import _ensure_fmus
    from fmu_export import build as fb

    calls = []
    monkeypatch.setattr(fb, "ensure_built", lambda out, names: calls.append(list(names)))
    _fake_fmu(tmp_path / "TwoLinkArm.fmu", {"source_sha256": "0" * 64})  # stale build
    _fake_fmu(tmp_path / "Reference.fmu", {"source_sha256": fb.source_hash("Reference")})
    _fake_fmu(tmp_path / "FSTC.fmu", {"kind": "native", "source_sha256": "1" * 64})
    _fake_fmu(tmp_path / "FSMC.fmu", None)  # not built by this project
    names = ["TwoLinkArm", "Reference", "FSTC", "FSMC", "Sensor"]
    with pytest.raises(Exception, match="Sensor"):  # the fake build wrote nothing
        _ensure_fmus(tmp_path, names, build=True)
    assert calls == [["TwoLinkArm", "Sensor"]]
    calls.clear()
    with pytest.raises(Exception, match="Sensor"):
        _ensure_fmus(tmp_path, names, build=False)  # --check builds nothing
    assert calls == []

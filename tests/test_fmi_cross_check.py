"""fmi-cross-check results: the layout, files and CSVs the cross-check repository expects,
accepted by fmpy's vendor-repository validator; the references equal the closed loop."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy.cross_check.validate_vendor_repo import read_csv, validate_repo

from cosim import __version__
from cosim.cli import main
from cosim.engine.master import Master
from cosim.study.fmi_cross_check import TOOL
from cosim.study.paper_fmu import load_build_script
from cosim.study.paper_ssp import write_paper_ssp

NAMES = ["IT2AFSTC", "FSTC", "FSMC", "TwoLinkArm", "Reference"]


@pytest.fixture(scope="module")
def repo(tmp_path_factory):
    import shutil

    from _fmu_support import built_fmus

    fmus = tmp_path_factory.mktemp("xc_fmus")
    for name in NAMES:
        shutil.copy2(built_fmus() / f"{name}.fmu", fmus)
    assert load_build_script().ensure_built(fmus, NAMES) == []  # fresh copies: kept
    out = tmp_path_factory.mktemp("xc_repo")
    assert main(["fmi-cross-check", "--out", str(out), "--fmu-dir", str(fmus),
                 "--t-end", "0.5", "--only", "IT2AFSTC", "TwoLinkArm", "Reference"]) == 0
    return out, fmus


def test_layout_and_fmpy_validator(repo):
    out, _ = repo
    base = out / "fmus" / "2.0" / "cs" / "linux64" / TOOL / __version__
    for name in ("IT2AFSTC", "TwoLinkArm", "Reference"):
        d = base / name
        assert (d / f"{name}.fmu").is_file() and (d / "README.md").is_file()
        assert (d / f"{name}_ref.csv").is_file() and (d / f"{name}_ref.opt").is_file()
        assert (d / f"{name}_in.csv").is_file() == (name != "Reference")
        assert "StopTime,0.5" in (d / f"{name}_ref.opt").read_text()
    fmu_count, result_count, problems = validate_repo(str(out))
    assert (fmu_count, result_count, problems) == (3, 0, [])


def test_references_equal_the_closed_loop(repo):
    out, fmus = repo
    base = out / "fmus" / "2.0" / "cs" / "linux64" / TOOL / __version__
    ssp = write_paper_ssp(out.parent / "loop.ssp", fmus / "IT2AFSTC.fmu",
                          fmus / "TwoLinkArm.fmu", fmus / "Reference.fmu", stop_time=0.5,
                          complete=False)
    loop = Master(ssp, step=1e-3).run(stop_time=0.5).data
    arm = read_csv(base / "TwoLinkArm" / "TwoLinkArm_ref.csv")
    ctrl = read_csv(base / "IT2AFSTC" / "IT2AFSTC_ref.csv")
    ref = read_csv(base / "Reference" / "Reference_ref.csv")
    assert len(arm) == len(loop) == 501
    for i in (1, 2):
        assert np.array_equal(arm[f"q[{i}]"], loop[f"Arm.q[{i}]"])
        assert np.array_equal(arm[f"dq[{i}]"], loop[f"Arm.dq[{i}]"])
        assert np.array_equal(ctrl[f"u[{i}]"], loop[f"Controller.u[{i}]"])
        assert np.array_equal(ref[f"ddq_ref[{i}]"], loop[f"Reference.ddq_ref[{i}]"])


def test_bad_options_exit_2(tmp_path, capsys):
    assert main(["fmi-cross-check", "--out", str(tmp_path), "--t-end", "-1"]) == 2
    assert "--t-end" in capsys.readouterr().err


@pytest.fixture(scope="module")
def repo3(tmp_path_factory):
    """The FMI 3.0 results, from the suite's native build next to its pythonfmu contract
    (fresh: nothing rebuilt)."""
    import shutil

    from _fmu_support import built_fmus
    from _native_support import native_fmus

    fmus = tmp_path_factory.mktemp("xc3_fmus")
    for name in NAMES:
        shutil.copy2(built_fmus() / f"{name}.fmu", fmus / f"{name}.fmu")
    shutil.copytree(native_fmus() / "native-fmi3", fmus / "native-fmi3")
    out = tmp_path_factory.mktemp("xc3_repo")
    assert main(["fmi-cross-check", "--fmi", "3", "--out", str(out), "--fmu-dir", str(fmus),
                 "--t-end", "0.5", "--only", "IT2AFSTC", "TwoLinkArm", "Reference"]) == 0
    return out, fmus / "native-fmi3"


@pytest.mark.fmu
def test_fmi3_results_layout_validator_and_closed_loop(repo3):
    from fmpy.cross_check.validate_vendor_repo import validate_test_fmu

    out, fmus = repo3
    base = out / "fmus" / "3.0" / "cs" / "linux64" / TOOL / __version__
    for name in ("IT2AFSTC", "TwoLinkArm", "Reference"):
        d = base / name
        assert validate_test_fmu(str(d)) == [], name
        assert "FMI 3.0 co-simulation" in (d / "README.md").read_text()
        assert (d / f"{name}.fmu").read_bytes() == (fmus / f"{name}.fmu").read_bytes()
    ssp = write_paper_ssp(out.parent / "loop3.ssp", fmus / "IT2AFSTC.fmu",
                          fmus / "TwoLinkArm.fmu", fmus / "Reference.fmu", stop_time=0.5,
                          complete=False)
    loop = Master(ssp, step=1e-3).run(stop_time=0.5).data
    arm = read_csv(base / "TwoLinkArm" / "TwoLinkArm_ref.csv")
    ctrl = read_csv(base / "IT2AFSTC" / "IT2AFSTC_ref.csv")
    assert len(arm) == len(loop) == 501
    for i in (1, 2):
        assert np.array_equal(arm[f"q[{i}]"], loop[f"Arm.q[{i}]"])
        assert np.array_equal(ctrl[f"u[{i}]"], loop[f"Controller.u[{i}]"])

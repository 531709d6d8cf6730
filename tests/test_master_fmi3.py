"""Issue 19: the master runs FMI 3.0 Co-Simulation FMUs (fmpy's FMU3Slave) and mixed FMI
2.0/3.0 systems read from SSP with everything the FMI 2.0 path has: the paper's five runs
through the native FMI 3.0 FMUs equal the FMI 2.0 runs exactly (Gauss-Seidel and Jacobi),
the derived order and delay report, parameters of every FMI 3.0 type the FMUs declare,
failures naming component and source, partial results, isolation, ``cosim validate``, SSPs."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest
from _native_support import native_fmus

from cosim.cli import main as cli
from cosim.engine.isolate import run_isolated
from cosim.engine.master import Master
from cosim.engine.ssp import read_system
from cosim.engine.validate import validate_fmu
from cosim.study.experiments import BEYOND_PAPER_RUNS, PAPER_RUNS
from cosim.study.paper_fmu import PAPER_FMU, write_run_ssp
from cosim.study.paper_ssp import write_paper_ssp

pytestmark = pytest.mark.fmu
T = 2.0
NAMES = ("IT2AFSTC", "FSTC", "FSMC", "TwoLinkArm", "Reference")


@pytest.fixture(scope="module")
def native() -> Path:
    return native_fmus()


def _dirs(native: Path) -> dict[int, Path]:
    return {2: native / "native", 3: native / "native-fmi3"}


def _equal(a: np.ndarray, b: np.ndarray) -> None:
    assert a.dtype.names == b.dtype.names and len(a) == len(b)
    for k in a.dtype.names:
        assert np.array_equal(a[k], b[k]), k


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_paper_runs_through_fmi3_equal_fmi2_exactly(native, tmp_path, algorithm):
    for run in PAPER_RUNS:
        data, reports = {}, {}
        for v, d in _dirs(native).items():
            ssp = write_run_ssp(tmp_path / f"fmi{v}", run, d, T)
            m = Master(ssp, step=run.h, algorithm=algorithm)
            assert m.units["Controller"].fmi == v
            reports[v] = m.timing_report()
            r = m.run(stop_time=T)
            assert r.ok, (run.name, v, r.error)
            data[v] = r.data
        assert reports[2] == reports[3]
        if algorithm == "gauss-seidel":
            assert reports[3] == ["order (gauss-seidel): Controller, Arm, Reference",
                                  "delays: none"]
        _equal(data[2], data[3])


def test_mixed_fmi2_fmi3_system_equals_the_fmi2_system(native, tmp_path):
    d = _dirs(native)
    ssp2 = write_paper_ssp(tmp_path / "all2.ssp", d[2] / "IT2AFSTC.fmu",
                           d[2] / "TwoLinkArm.fmu", d[2] / "Reference.fmu", stop_time=T)
    mixed = write_paper_ssp(tmp_path / "mixed.ssp", d[3] / "IT2AFSTC.fmu",
                            d[2] / "TwoLinkArm.fmu", d[3] / "Reference.fmu", stop_time=T)
    m = Master(mixed, step=1e-3)
    assert [m.units[n].fmi for n in ("Controller", "Arm", "Reference")] == [3, 2, 3]
    for alg in ("gauss-seidel", "jacobi"):
        _equal(Master(ssp2, step=1e-3, algorithm=alg).run().data,
               Master(mixed, step=1e-3, algorithm=alg).run().data)


def test_fmi3_parameters_float64_boolean_string(native, tmp_path):
    d = _dirs(native)
    params = {"Arm.coriolis_paper": True, "Arm.integrator": "rk4", "Arm.substep": 2.5e-4,
              "Controller.lambda[1]": 7.5, "Arm.q0[1]": 0.9}
    out = {}
    for v in (2, 3):
        ssp = write_paper_ssp(tmp_path / f"p{v}.ssp", d[v] / "IT2AFSTC.fmu",
                              d[v] / "TwoLinkArm.fmu", d[v] / "Reference.fmu", stop_time=0.5)
        out[v] = Master(ssp, step=1e-3).run(params=params).data
    _equal(out[2], out[3])
    default = Master(tmp_path / "p3.ssp", step=1e-3).run().data
    assert out[3]["Arm.q[1]"][0] == 0.9 and default["Arm.q[1]"][0] != 0.9
    assert not np.array_equal(out[3]["Controller.u[1]"], default["Controller.u[1]"])
    from cosim.engine.master import MasterError

    with pytest.raises(MasterError, match=r"parameter Arm.substep = 'x': not a number"):
        Master(tmp_path / "p3.ssp", step=1e-3).run(params={"Arm.substep": "x"})
    with pytest.raises(MasterError, match=r"Controller.lambda\[1\] = 'nan': must be finite"):
        Master(tmp_path / "p3.ssp", step=1e-3).run(params={"Controller.lambda[1]": "nan"})


def test_fmi3_ssp_declares_fmi2_connector_types_and_keeps_every_parameter(native, tmp_path):
    d = _dirs(native)
    ssp = write_paper_ssp(tmp_path / "p3.ssp", d[3] / "IT2AFSTC.fmu", d[3] / "TwoLinkArm.fmu",
                          d[3] / "Reference.fmu", parameters={"Arm.coriolis_paper": True})
    with zipfile.ZipFile(ssp) as z:
        ssd = z.read("SystemStructure.ssd").decode()
    assert "<ssc:Real" in ssd and "Float64" not in ssd
    assert '<ssv:String value="dp5"' in ssd and '<ssv:Boolean value="true"' in ssd
    system = read_system(ssp)
    assert system.parameters["Arm.coriolis_paper"] is True
    assert system.parameters["Arm.integrator"] == "dp5"


def test_fmi3_failure_names_the_source_and_keeps_the_rows(native, tmp_path):
    d = _dirs(native)
    ssp = write_paper_ssp(tmp_path / "p3.ssp", d[3] / "IT2AFSTC.fmu", d[3] / "TwoLinkArm.fmu",
                          d[3] / "Reference.fmu", stop_time=1.0)
    r = Master(ssp, step=1e-3).run(stop_time=0.05, params={"Arm.substep": 1e-3,
                                                            "Arm.q0[1]": 1e6})
    assert r.status == "failed" and r.failure["function"].startswith("fmi3")
    assert r.failure["component"] in ("Arm", "Controller") and len(r.data) >= 1
    # a stop condition on an FMI 3.0 output, and the rows up to it
    r = Master(ssp, step=1e-3).run(stop_time=1.0, stop_if={"Controller.e[1]": 1e-3,
                                                            "Arm.q[1]": float("inf")})
    assert r.status == "stopped" and r.failure["variable"] == "Controller.e[1]"
    assert len(r.data) == r.steps + 1


def test_fmi3_isolated_run_equals_the_in_process_run(native, tmp_path):
    d = _dirs(native)
    ssp = write_paper_ssp(tmp_path / "p3.ssp", d[3] / "IT2AFSTC.fmu", d[3] / "TwoLinkArm.fmu",
                          d[3] / "Reference.fmu", stop_time=0.5)
    started = []
    r = run_isolated(ssp, {"step": 1e-3}, {"stop_time": 0.5}, on_start=started.append)
    assert r.ok, r.error
    assert started and "Controller, Arm, Reference" in started[0]["timing"][0]
    _equal(r.data, Master(ssp, step=1e-3).run(stop_time=0.5).data)


def test_cosim_run_and_validate_on_fmi3(native, tmp_path, capsys):
    d = _dirs(native)
    for name in NAMES:
        problems = [p for p in validate_fmu(d[3] / f"{name}.fmu") if p.severity != "warning"]
        assert problems == [], (name, problems)
    assert cli(["validate", *(str(d[3] / f"{n}.fmu") for n in NAMES)]) == 0
    ssp = write_paper_ssp(tmp_path / "p3.ssp", d[3] / "FSTC.fmu", d[3] / "TwoLinkArm.fmu",
                          d[3] / "Reference.fmu", stop_time=0.2)
    code = cli(["run", str(ssp), "--step", "1e-3", "--out", str(tmp_path / "o"), "--quiet"])
    assert code == 0, capsys.readouterr().err
    assert (tmp_path / "o" / "result.csv").is_file()


def test_paper_fmu_names_cover_fmi3(native):
    for name in set(PAPER_FMU[r.name] for r in PAPER_RUNS):
        assert (_dirs(native)[3] / f"{name}.fmu").is_file()


@pytest.fixture(scope="module")
def study_dir(native, tmp_path_factory) -> Path:
    """The pythonfmu contract and both native builds in one folder, as ``cosim paper``
    keeps them (nothing stale: nothing is rebuilt)."""
    import shutil

    from _fmu_support import built_fmus

    d = tmp_path_factory.mktemp("fmi3_study")
    presets = ("IT2AFSTCsmooth", "IT2AFSTCsmoothnoise", "IT2AFSTCrobustG")
    for name in NAMES + presets:
        shutil.copy2(built_fmus() / f"{name}.fmu", d / f"{name}.fmu")
    for sub in ("native", "native-fmi3"):
        shutil.copytree(native / sub, d / sub)
    return d


def test_cosim_paper_native_fmi3_equals_fmi2_exactly(study_dir, tmp_path, capsys):
    import json

    from cosim.study.paper_fmu import run_paper_through_fmus

    runs = PAPER_RUNS + BEYOND_PAPER_RUNS  # cosim paper's default: the presets too
    two = run_paper_through_fmus(tmp_path / "fmi2", t_end=0.5, ss_start=0.125, runs=runs,
                                 fmu_dir=study_dir, native=True, figures=False)
    assert two["rebuilt"] == []
    code = cli(["paper", "--native", "--fmi", "3", "--fmu-dir", str(study_dir), "--t-end", "0.5",
                "--ss-start", "0.125", "--no-figures", "--quiet", "--out", str(tmp_path / "fmi3")])
    assert code == 0, capsys.readouterr().err
    m2 = json.loads((tmp_path / "fmi2" / "metrics.json").read_text())
    m3 = json.loads((tmp_path / "fmi3" / "metrics.json").read_text())
    assert sorted(m3) == sorted(r.name for r in runs)
    for run in runs:
        a, b = dict(m2[run.name]), dict(m3[run.name])
        for x in (a, b):
            x.pop("steps_per_s", None)
            x.pop("wall_s", None)
        assert a == b, run.name
        assert (tmp_path / "fmi2" / f"{run.name}.csv").read_bytes() == \
            (tmp_path / "fmi3" / f"{run.name}.csv").read_bytes()
    with zipfile.ZipFile(tmp_path / "fmi3" / "paper_IT2-AFSTC.ssp") as z:
        md = z.read("resources/Controller.fmu")
    assert b'fmiVersion="3.0"' in zipfile.ZipFile(__import__("io").BytesIO(md)).read(
        "modelDescription.xml")
    assert "native FMI 3.0 FMUs" in (tmp_path / "fmi3" / "report.md").read_text()


def test_cosim_paper_fmi3_needs_native(capsys, tmp_path):
    assert cli(["paper", "--fmi", "3", "--out", str(tmp_path / "x")]) == 2
    assert "--fmi 3 needs --native" in capsys.readouterr().err


def test_crosscheck_fmi3_and_mixed_systems(native, tmp_path):
    kinds = (3, 2, 3)  # FMI 3.0 controller and reference, FMI 2.0 arm
    from cosim.engine.crosscheck import _run_foreign, crosscheck

    d = _dirs(native)
    ssp = write_paper_ssp(tmp_path / "xc.ssp", d[kinds[0]] / "IT2AFSTC.fmu",
                          d[kinds[1]] / "TwoLinkArm.fmu", d[kinds[2]] / "Reference.fmu",
                          stop_time=0.2)
    rows = {(r.host, r.algorithm): r for r in crosscheck(ssp)}
    assert rows[("cosim", "gauss-seidel")].status == rows[("cosim", "jacobi")].status == "ok"
    container = rows[("fmpy-container", "jacobi")]
    assert container.status == "ok" and container.worst == 0.0, container.error
    lc = rows[("libcosim", "jacobi")]
    assert lc.status == "not supported" and "FMI 1.0 and 2.0 only" in lc.error
    ecos = rows[("ecos", "jacobi")]  # optional host (ecospy needs Debian's libtbb12)
    assert (ecos.status, ecos.worst if ecos.status == "ok" else 0.0) in \
        {("ok", 0.0), ("not installed", 0.0)}, ecos.error
    # the "not supported" row is what libcosim does with the file, not a guess
    with pytest.raises(RuntimeError, match="Unable to create execution"):
        _run_foreign("libcosim", ssp, 0.2, 1e-3, ["Controller.u[1]"], 120)


def test_campaign_over_an_fmi3_folder_equals_the_fmi2_folder(native, tmp_path):
    import csv

    from cosim.campaign.execute import run_campaign

    spec = tmp_path / "spec.toml"
    spec.write_text('[campaign]\nname = "fmi3"\nseed = 1\nsamples = 2\nstop_time = 0.3\n'
                    'step = 1e-3\nss_start = 0.1\n[system]\npaper_loop = true\n'
                    '[fixed]\n"Arm.coriolis_paper" = true\n[grid]\ncontroller = ["IT2AFSTC"]\n'
                    '[random]\n"Arm.q0[1]" = { dist = "uniform", low = -1.0, high = 1.0 }\n'
                    '"Arm.d_amp[1]" = { dist = "uniform", low = 0.1, high = 1.0 }\n')
    rows = {}
    for v, d in _dirs(native).items():
        from cosim.campaign.spec import load_spec

        run_campaign(load_spec(spec, fmu_dir=d), tmp_path / f"out{v}", workers=1, quiet=True,
                     report=False)
        with open(tmp_path / f"out{v}" / "results.csv") as f:
            rows[v] = [{k: x for k, x in r.items() if k not in ("sim_s", "wall_s", "worker")}
                       for r in csv.DictReader(f)]
    assert len(rows[3]) == 2 and all(r["status"] in ("bounded", "unbounded") for r in rows[3])
    assert rows[2] == rows[3]

"""The paper's SSPs are complete: alone they reproduce each run in this master (equal to the
in-process study) and in libcosim and ecos (equal to this master's Jacobi run); ``cosim
crosscheck`` compares the hosts, lists the missing ones and fails beyond its tolerance."""

from __future__ import annotations

import zipfile

import numpy as np
import pytest

from cosim.cli import main
from cosim.engine import crosscheck as xc
from cosim.engine.master import Master
from cosim.engine.ssp import System, read_system, write_ssp
from cosim.study.experiments import PAPER_RUNS
from cosim.study.inprocess import run_closed_loop
from cosim.study.paper_fmu import trajectory_from_result, write_run_ssp
from cosim.study.paper_ssp import paper_connections

T = 1.0  # the run alone against the study
T_HOSTS = 0.5  # the foreign hosts against this master (a difference shows from the first step)


@pytest.fixture(scope="module")
def fmu_dir():
    from _fmu_support import built_fmus

    return built_fmus()


@pytest.mark.parametrize("run", PAPER_RUNS, ids=[r.name for r in PAPER_RUNS])
def test_run_ssp_alone_equals_the_study(fmu_dir, tmp_path, run):
    ssp = write_run_ssp(tmp_path, run, fmu_dir, t_end=T)
    system = read_system(ssp)
    assert system.parameters["Arm.coriolis_paper"] is True
    assert system.parameters["Arm.integrator"] == "dp5"
    with zipfile.ZipFile(ssp) as zf:  # every component's values in one set name, "run"
        ssd = zf.read("SystemStructure.ssd").decode()
    assert ssd.count('<ssv:ParameterSet version="1.0" name="run">') == 3
    res = Master(ssp, step=run.h).run()  # no parameters from outside: the file is the run
    assert res.ok and res.steps == round(T / run.h)
    fmu = trajectory_from_result(run.name, res, run.h, T)
    ref = run_closed_loop(run.controller_config(), run.arm_params(), None, h=run.h, t_end=T,
                          x0=run.x0, substep=run.substep, integrator=run.integrator)
    for attr in ("q", "dq", "u", "e", "s", "gain_a", "gain_b"):
        assert np.array_equal(getattr(fmu, attr), getattr(ref, attr)), attr


def test_high_gain_ssp_carries_its_gains(fmu_dir, tmp_path):
    run = next(r for r in PAPER_RUNS if r.name == "FSTC-high")
    params = read_system(write_run_ssp(tmp_path, run, fmu_dir, t_end=T)).parameters
    cfg = run.controller_config()
    assert params["Controller.alpha[1]"] == cfg.alpha[0] != \
        next(r for r in PAPER_RUNS if r.name == "FSTC").controller_config().alpha[0]
    assert params["Controller.beta[2]"] == cfg.beta[1]


@pytest.mark.parametrize("run", PAPER_RUNS, ids=[r.name for r in PAPER_RUNS])
def test_foreign_hosts_equal_this_master_in_jacobi(fmu_dir, tmp_path, run):
    ssp = write_run_ssp(tmp_path, run, fmu_dir, t_end=T_HOSTS)
    rows = {r.host: r for r in xc.crosscheck(ssp, step=run.h,
                                             hosts=["libcosim", "ecos", "fmpy-container"])}
    assert rows["libcosim"].status == "ok", rows["libcosim"].error
    assert rows["libcosim"].algorithm == "jacobi"
    assert rows["libcosim"].worst == 0.0
    assert set(rows["libcosim"].max_abs) >= {"Arm.q[1]", "Controller.u[2]"}
    for host in ("ecos", "fmpy-container"):  # where installed: exact too
        if rows[host].status != "not installed":
            assert rows[host].status == "ok", rows[host].error
            assert rows[host].algorithm == "jacobi" and rows[host].worst == 0.0


def test_crosscheck_command_table_and_exit_status(fmu_dir, tmp_path, capsys):
    run = next(r for r in PAPER_RUNS if r.name == "FSMC")
    ssp = write_run_ssp(tmp_path, run, fmu_dir, t_end=T)
    assert main(["crosscheck", str(ssp), "--stop-time", "0.2"]) == 0
    out = capsys.readouterr().out
    assert "| cosim | gauss-seidel | ok |" in out and "| libcosim | jacobi | ok |" in out
    assert "| fmpy-container | jacobi |" in out
    assert "Controller.u[1]" in out.splitlines()[0]  # connected outputs as columns
    # a system-level set with qualified names: libcosim ignores it -> differs -> exit 1
    comps = read_system(ssp).components
    bad = write_ssp(tmp_path / "system_level.ssp",
                    System(name="S", components=dict(comps), connections=paper_connections(),
                           parameters={"Arm.m1": 1.5}, stop_time=0.2),
                    parameter_level="system")
    assert main(["crosscheck", str(bad), "--host", "libcosim"]) == 1
    err = capsys.readouterr().err
    assert "libcosim (jacobi): max abs difference" in err
    assert main(["crosscheck", str(bad), "--host", "libcosim", "--tol", "1e9"]) == 0


def test_a_host_not_installed_is_listed(fmu_dir, tmp_path, monkeypatch):
    run = next(r for r in PAPER_RUNS if r.name == "FSTC")
    ssp = write_run_ssp(tmp_path, run, fmu_dir, t_end=0.05)
    monkeypatch.setitem(xc.HOSTS, "libcosim", ("no_such_module_xyz", "jacobi"))
    rows = xc.crosscheck(ssp, hosts=["libcosim"])
    assert [(r.host, r.algorithm, r.status) for r in rows] == [
        ("cosim", "gauss-seidel", "ok"), ("cosim", "jacobi", "ok"),
        ("libcosim", "jacobi", "not installed")]
    assert "| libcosim | jacobi | not installed |" in xc.format_table(rows)


def test_crosscheck_rejects_bad_options(fmu_dir, tmp_path, capsys):
    run = next(r for r in PAPER_RUNS if r.name == "FSTC")
    ssp = write_run_ssp(tmp_path, run, fmu_dir, t_end=0.05)
    assert main(["crosscheck", str(ssp), "--step", "3.3e-10"]) == 2
    assert "whole number of nanoseconds" in capsys.readouterr().err
    assert main(["crosscheck", str(ssp), "--stop-time", "0.0105"]) == 2
    assert "not a whole number of steps" in capsys.readouterr().err
    assert main(["crosscheck", str(ssp), "--tol", "-1"]) == 2

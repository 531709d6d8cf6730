"""Hosts exit cleanly after using the FMUs (issue 15).

pythonfmu 0.7.0's export library finalised the interpreter from a library destructor at exit and
aborted its hosts after their work was done (the C host returning from main: 2 of 30 runs here;
the issue saw 11 of 60 fmpy processes elsewhere). The FMUs now ship this project's export
library (fmu_export/c/fmi2_python_slave.c). These tests run the hosts a tool user has, in a venv
of their own with fmpy and numpy only (the suite's venv has the dev extra, which changes the
outcome), and hold the aborts at zero.
"""

from __future__ import annotations

import subprocess
import zipfile

import pytest
from _exit_hosts import (
    ABORT_CODES,
    ARM_IN,
    C_MULTI_SRC,
    FIVE,
    IN_VALUES,
    PAPER_LOOP,
    clean_env,
    compile_c_host,
    extract,
    fmpy_table,
    make_clean_venv,
    run_c_host_once,
    run_multi_host_once,
    site_packages,
)
from _fmu_support import built_fmus, run_scenario

pytestmark = pytest.mark.fmu

#: fmpy processes per FMU (half with terminate/freeInstance): 30 exits in all; at the rate
#: of the issue's 11 aborts in 60 exits, P(no abort in 30) = 0.82**30 < 0.003.
RUNS_PER_FMU = 6
C_HOST_RUNS = 6


@pytest.fixture(scope="module")
def fmpy_venv(tmp_path_factory):
    """A fresh venv with fmpy and numpy only (pip from the local index, once per module)."""
    return make_clean_venv(tmp_path_factory.mktemp("exit_venv") / "venv")


@pytest.fixture(scope="module")
def extracted(tmp_path_factory):
    base = tmp_path_factory.mktemp("exit_fmus")
    return {n: extract(built_fmus() / f"{n}.fmu", base / n) for n in FIVE}


@pytest.fixture(scope="module")
def c_host(tmp_path_factory):
    return compile_c_host(tmp_path_factory.mktemp("exit_c_host"))


def test_fmus_ship_the_projects_export_library():
    for name in FIVE:
        with zipfile.ZipFile(built_fmus() / f"{name}.fmu") as zf:
            names = zf.namelist()
            lib = zf.read(f"binaries/linux64/{name}.so")
        assert b"the host process's CPython" in lib, name  # a string of fmi2_python_slave.c
        # pythonfmu's win64 DLL was never tested: it is not shipped
        assert not any(n.startswith("binaries/win64/") for n in names), names


def test_fmpy_processes_exit_without_abort(fmpy_venv, extracted, tmp_path):
    dirs = {n: d for n, (d, _, _) in extracted.items()}
    rows, problems = fmpy_table(fmpy_venv / "bin" / "python", dirs, RUNS_PER_FMU, tmp_path)
    assert sum(r[1] for r in rows) == RUNS_PER_FMU * len(FIVE)
    assert [r for r in rows if r[2]] == [], rows  # no aborts, with and without freeInstance
    assert problems == [], problems[:3]  # and every run finished its work and exited 0


def test_c_host_returning_from_main_exits_zero_with_right_results(c_host, fmpy_venv, extracted):
    d, guid, vr = extracted["IT2AFSTC"]
    ins = [f"{vr[n]}={v!r}" for n, v in zip(ARM_IN, IN_VALUES)]
    outs = [vr["u[1]"], vr["u[2]"], vr["s[1]"], vr["gain_a[1]"]]
    ref = run_scenario("const", "IT2AFSTC", "300", *ins, *map(str, outs))
    assert ref["status"] == 0
    codes = []
    for _ in range(C_HOST_RUNS):  # no LD_PRELOAD, no PYTHONHOME, no _exit
        proc = run_c_host_once(c_host, d, "IT2AFSTC", guid, 300, ins, outs,
                               site_packages(fmpy_venv))
        codes.append(proc.returncode)
        assert proc.returncode not in ABORT_CODES, proc.stdout + proc.stderr
        assert proc.returncode == 0, proc.stdout + proc.stderr
        got = [float(ln.split()[2]) for ln in proc.stdout.splitlines() if ln.startswith("OUT ")]
        assert got == ref["outputs"]
    assert codes == [0] * C_HOST_RUNS


def test_c_host_with_every_fmu_exits_zero(c_host, fmpy_venv, extracted):
    for name in FIVE:
        d, guid, vr = extracted[name]
        out = vr[{"TwoLinkArm": "q[1]", "Reference": "q_ref[1]"}.get(name, "u[1]")]
        proc = run_c_host_once(c_host, d, name, guid, 50, [], [out],
                               site_packages(fmpy_venv))
        assert proc.returncode == 0, (name, proc.stdout + proc.stderr)
        assert "STEPS 50" in proc.stdout


def test_c_host_with_the_paper_loops_three_fmus_exits_zero(tmp_path, fmpy_venv, extracted):
    exe = compile_c_host(tmp_path, C_MULTI_SRC)
    loop = [(extracted[n][0], n, extracted[n][1]) for n in PAPER_LOOP]
    for _ in range(4):
        proc = run_multi_host_once(exe, loop, 300, site_packages(fmpy_venv))
        assert proc.returncode == 0, proc.stdout + proc.stderr
        assert "STEPS 300" in proc.stdout


def test_libcosimpy_process_exits_zero():
    r = run_scenario("libcosim", "IT2AFSTC", "200")
    assert r["ok"] and r["rows"] == 200, r
    assert r["returncode"] == 0, r["stderr"][-2000:]


def test_clean_venv_has_neither_pythonfmu_nor_the_project(fmpy_venv):
    py = fmpy_venv / "bin" / "python"
    proc = subprocess.run([str(py), "-c", "import importlib.util as u; print("
                           "[m for m in ('pythonfmu', 'fmu_controller', 'pytest', 'numpy', "
                           "'fmpy') if u.find_spec(m)])"], capture_output=True, text=True,
                          timeout=60, cwd="/", env=clean_env())
    assert proc.stdout.strip() == "['numpy', 'fmpy']", proc.stdout + proc.stderr

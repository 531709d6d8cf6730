"""Faults lose nothing: crashing, exiting and hanging FMUs under ``cosim run``, atomic and
marked partial results, interrupted runs, log lines attributed to the right component."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from fmus.build_test_fmus import build_all

from cosim.engine.isolate import run_isolated
from cosim.engine.master import Master
from cosim.engine.results import read_csv, read_result
from cosim.engine.ssp import System, write_ssp

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    return build_all(tmp_path_factory.getbasetemp() / "master_test_fmus")


def _ssp(fmus, tmp_path, mode, t_fail=0.5):
    system = System(name="f", components={"D": fmus["Dahlquist"], "F": fmus["Faulty"]},
                    parameters={"F.mode": mode, "F.t_fail": t_fail}, stop_time=1.0)
    return write_ssp(tmp_path / f"faulty{mode}.ssp", system)


def _cosim(*args, timeout=120, **kw):
    return subprocess.run([sys.executable, "-m", "cosim.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=str(ROOT), timeout=timeout, **kw)


@pytest.mark.parametrize("mode,signal_text", [(3, "SIGABRT"), (4, "SIGSEGV"),
                                              (5, "exit code 7")])
def test_crashing_fmu_keeps_the_rows_and_names_component_time_signal(fmus, tmp_path, mode,
                                                                     signal_text):
    ssp = _ssp(fmus, tmp_path, mode, t_fail=0.5)
    res = run_isolated(ssp, {"step": 1e-4}, {"stop_time": 1.0}, timeout=60)
    assert res.status == "failed"
    assert res.failure["component"] == "F"
    assert res.failure["time"] == pytest.approx(0.5, abs=1e-9)
    assert signal_text in res.failure["status"] and signal_text in res.error
    # every row to the last completed step (t = 0.5): from t = 0, contiguous, D still healthy
    n = len(res.data)
    assert n == 5001 and res.data["time"][-1] == pytest.approx(0.5, abs=1e-12)
    np.testing.assert_allclose(res.data["time"], np.arange(n) * 1e-4, atol=1e-12)
    np.testing.assert_allclose(res.data["D.x"], (1 - 1e-4) ** np.arange(n), rtol=1e-9)


def test_cosim_run_writes_partial_files_after_a_segfault(fmus, tmp_path):
    ssp = _ssp(fmus, tmp_path, 4, t_fail=0.5)
    out = tmp_path / "out"
    r = _cosim("run", ssp, "--step", "1e-4", "--stop-time", "1", "--out", out, "--quiet")
    assert r.returncode == 1, r.stderr
    assert "component F" in r.stderr and "SIGSEGV" in r.stderr and "t=0.5" in r.stderr
    meta = json.loads((out / "result.json").read_text())
    assert meta["partial"] is True and meta["status"] == "failed"
    first = (out / "result.csv").read_text().splitlines()[0]
    assert first.startswith("# partial:")
    data = read_csv(out / "result.csv")
    assert len(data) == meta["rows"] == 5001
    assert len(read_result(out / "result.npz")) == len(data)
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary left


def test_hanging_fmu_is_killed_at_the_timeout_with_its_rows(fmus, tmp_path):
    ssp = _ssp(fmus, tmp_path, 6, t_fail=0.5)
    out = tmp_path / "out"
    r = _cosim("run", ssp, "--step", "1e-4", "--stop-time", "1", "--out", out, "--quiet",
               "--timeout", "10")
    assert r.returncode == 1, r.stderr
    assert "time limit of 10 s" in r.stderr and "component F" in r.stderr
    meta = json.loads((out / "result.json").read_text())
    assert meta["status"] == "timeout" and meta["partial"] is True and meta["rows"] == 5001


def _communicate_or_dump(p: subprocess.Popen, timeout: float) -> str:
    """``p``'s stderr once it ends; if it does not end within ``timeout`` s, fail with where
    it hangs (faulthandler's traceback of every thread, on SIGABRT) and its process group."""
    try:
        return p.communicate(timeout=timeout)[1]
    except subprocess.TimeoutExpired:
        group = subprocess.run(["ps", "-o", "pid,stat,wchan:20,args", "-g", str(p.pid)],
                               capture_output=True, text=True).stdout
        p.send_signal(signal.SIGABRT)
        try:
            err = p.communicate(timeout=10)[1]
        finally:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGKILL)
        pytest.fail(f"cosim run did not end {timeout:g} s after the signal\n{group}\n{err}")


@pytest.mark.parametrize("how", ["SIGTERM", "Ctrl-C"])
def test_sigterm_ends_the_child_keeps_rows_and_cleans_up(fmus, tmp_path, how):
    ssp = _ssp(fmus, tmp_path, 6, t_fail=0.5)
    out = tmp_path / "out"
    env = dict(os.environ, TMPDIR=str(tmp_path), PYTHONFAULTHANDLER="1")
    # as from a terminal: SIGINT at its default, even when the suite itself runs with it
    # ignored (a background job of a non-interactive shell, whose children inherit that)
    p = subprocess.Popen([sys.executable, "-m", "cosim.cli", "run", str(ssp), "--step", "1e-4",
                          "--stop-time", "1", "--out", str(out), "--quiet"],
                         cwd=str(ROOT), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, env=env, start_new_session=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 60
    work = None
    while time.monotonic() < deadline:  # wait until the child hangs in F at t = 0.5
        runs = list(tmp_path.glob("cosim-run-*/progress"))
        page = runs[0].read_bytes() if runs else b""
        if page[8:9] == b"\x02" and int.from_bytes(page[:8], "little") == 5000:  # hung in F
            work = runs[0].parent
            break
        time.sleep(0.2)
    assert work is not None
    time.sleep(0.5)
    if how == "SIGTERM":
        p.send_signal(signal.SIGTERM)
    else:  # a terminal's Ctrl-C: SIGINT to the whole process group, the child included
        os.killpg(p.pid, signal.SIGINT)
    err = _communicate_or_dump(p, 60)
    assert p.returncode == 130, err
    assert "interrupted" in err and "Fatal" not in err
    meta = json.loads((out / "result.json").read_text())
    assert meta["status"] == "interrupted" and meta["partial"] is True and meta["rows"] == 5001
    assert not work.exists()
    assert not list(tmp_path.glob("cosim-*"))  # nor the parent's nor the child's FMU folders


def test_out_naming_a_file_is_refused_and_a_reused_folder_never_mixes_runs(fmus, tmp_path):
    ssp = _ssp(fmus, tmp_path, 0, t_fail=10.0)
    f = tmp_path / "taken"
    f.write_text("mine")
    r = _cosim("run", ssp, "--step", "0.1", "--stop-time", "1", "--out", f, "--quiet")
    assert r.returncode == 2 and "not a folder" in r.stderr
    assert f.read_text() == "mine"
    # a folder holding a previous run's files: cleared before the next run starts, so a run
    # that then cannot start (unknown parameter) leaves nothing of the old "ok" run
    out = tmp_path / "out"
    out.mkdir()
    for suffix in (".csv", ".npz", ".json"):
        (out / f"result{suffix}").write_text("old run")
    (out / "mine.txt").write_text("not a result")
    r = _cosim("run", ssp, "--step", "0.1", "--stop-time", "1", "--out", out, "--quiet",
               "--param", "F.nope=1")
    assert r.returncode == 2 and "nope" in r.stderr
    assert sorted(p.name for p in out.iterdir()) == ["mine.txt"]


def test_log_lines_are_attributed_to_the_failing_component(fmus):
    # two instances of the same faulty FMU: only G discards, and only G's buffer has the line
    system = System(name="two", components={"F": fmus["Faulty"], "G": fmus["Faulty"],
                                            "D": fmus["Dahlquist"]},
                    parameters={"F.t_fail": 10.0, "G.t_fail": 0.3, "F.mode": 0,
                                "G.mode": 0})
    res = Master(system, step=0.1, order=["G", "F", "D"]).run(stop_time=1.0)
    assert res.failure["component"] == "G"
    assert any("rejected" in ln for ln in res.failure["log"])
    assert not any("rejected" in ln for ln in res.log["F"])
    assert not any("rejected" in ln for ln in res.log["D"])


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")


def test_a_hung_child_dies_with_its_killed_parent(fmus, tmp_path):
    ssp = _ssp(fmus, tmp_path, 6, t_fail=0.05)
    code = ("import sys; from cosim.engine.isolate import run_isolated; "
            f"run_isolated({str(ssp)!r}, {{'step': 1e-3}}, {{'stop_time': 1.0}}, timeout=600)")
    env = dict(os.environ, TMPDIR=str(tmp_path))
    parent = subprocess.Popen([sys.executable, "-c", code], cwd=str(ROOT), env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    child = None
    while time.monotonic() < deadline and child is None:
        runs = list(tmp_path.glob("cosim-run-*/progress"))
        page = runs[0].read_bytes() if runs else b""
        if page[8:9] == b"\x02" and int.from_bytes(page[:8], "little") == 50:  # hung in F
            kids = Path(f"/proc/{parent.pid}/task/{parent.pid}/children").read_text().split()
            child = int(kids[0]) if kids else None
        time.sleep(0.2)
    assert child is not None and _alive(child)
    parent.kill()  # kill -9: no cleanup code runs in the parent
    parent.wait()
    deadline = time.monotonic() + 30
    while _alive(child) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _alive(child)

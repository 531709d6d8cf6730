"""No row lost (issue 21): an FMU that aborts, segfaults, hangs or whose process is killed at
t = 0.5 s keeps every row up to the last completed communication step, in ``cosim run``
(:func:`cosim.engine.isolate.run_isolated`), in campaigns and in ``cosim paper``.

The test FMU ``Faulty`` (tests/fmus/cosim_test_faulty.py) fails in the step from t_fail = 0.5:
with h = 1 ms the rows at t = 0, 1 ms, ..., 0.5 s (501 rows) are complete when it fails, and
every one of them must be kept (before: the rows crossed in blocks of 2,000 steps, so 1 row).
"""

from __future__ import annotations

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

from cosim.campaign.execute import run_campaign
from cosim.campaign.table import read_table
from cosim.engine.isolate import rows_done, run_isolated
from cosim.engine.master import Master
from cosim.engine.results import read_csv
from cosim.engine.ssp import System, write_ssp

ROOT = Path(__file__).resolve().parents[1]
H = 1e-3
#: mode of the Faulty FMU -> what the failure says
MODES = {3: "SIGABRT", 4: "SIGSEGV", 5: "exit code 7", 6: "time limit"}


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return build_all(tmp_path_factory.getbasetemp() / "master_test_fmus")


def _ssp(fmus, d: Path, mode: int) -> Path:
    system = System(name="f", components={"D": fmus["Dahlquist"], "F": fmus["Faulty"]},
                    parameters={"F.mode": mode, "F.t_fail": 0.5}, stop_time=1.0)
    return write_ssp(d / f"faulty{mode}.ssp", system)


def _assert_rows_to_half_second(data, decimate: int = 1) -> None:
    n = 1 + 500 // decimate
    assert len(data) == n, len(data)
    np.testing.assert_allclose(data["time"], np.arange(n) * decimate * H, atol=1e-12)
    np.testing.assert_allclose(data["D.x"], (1 - H) ** (np.arange(n) * decimate), rtol=1e-9)


@pytest.mark.parametrize("mode", sorted(MODES))
def test_run_isolated_keeps_every_row_to_the_last_completed_step(fmus, tmp_path, mode):
    ssp = _ssp(fmus, tmp_path, mode)
    res = run_isolated(ssp, {"step": H}, {"stop_time": 1.0},
                       timeout=6.0 if mode == 6 else 60.0)
    assert res.status == ("timeout" if mode == 6 else "failed")
    assert MODES[mode] in res.error and res.failure["component"] == "F"
    assert res.failure["time"] == pytest.approx(0.5, abs=1e-9) and res.steps == 500
    _assert_rows_to_half_second(res.data)


def test_decimated_record_keeps_its_rows_too(fmus, tmp_path):
    res = run_isolated(_ssp(fmus, tmp_path, 4), {"step": H}, {"stop_time": 1.0, "decimate": 3})
    assert res.status == "failed"
    _assert_rows_to_half_second(res.data, decimate=3)


def test_rows_done_counts_row_zero_and_each_completed_decimated_period():
    assert rows_done(0, 1, 0) == 0  # nothing recorded yet (no row 0)
    assert rows_done(0, 1, 1) == 1
    assert rows_done(500, 1, 1) == 501
    assert rows_done(500, 3, 1) == 167
    assert rows_done(999, 1, 1001) == 1001  # the child said more: the run had ended


def test_a_finished_isolated_run_equals_the_in_process_run(fmus, tmp_path):
    ssp = _ssp(fmus, tmp_path, 0)  # mode 0 discards from t = 0.5: stop before
    for decimate in (1, 7):
        a = run_isolated(ssp, {"step": H}, {"stop_time": 0.3, "decimate": decimate})
        b = Master(ssp, step=H).run(stop_time=0.3, decimate=decimate)
        assert a.ok and b.ok and a.steps == b.steps == 300
        assert a.data.dtype == b.data.dtype and np.array_equal(a.data, b.data)
    failed = run_isolated(ssp, {"step": H}, {"stop_time": 1.0})  # a Discard: a master failure
    direct = Master(ssp, step=H).run(stop_time=1.0)
    assert failed.status == direct.status == "failed"
    assert np.array_equal(failed.data, direct.data) and len(direct.data) == 501


def _children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(x) for x in text.split()]


def test_cosim_run_whose_child_is_killed_keeps_its_rows(fmus, tmp_path):
    ssp = _ssp(fmus, tmp_path, 6)  # hangs in the step from 0.5: then the child is killed
    out = tmp_path / "out"
    env = dict(os.environ, TMPDIR=str(tmp_path))
    p = subprocess.Popen([sys.executable, "-m", "cosim.cli", "run", str(ssp), "--step", "1e-3",
                          "--stop-time", "1", "--out", str(out), "--quiet"], cwd=str(ROOT),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:  # until the child hangs in F (progress page)
        pages = list(tmp_path.glob("cosim-run-*/progress"))
        page = pages[0].read_bytes() if pages else b""
        if page[8:9] == b"\x02" and int.from_bytes(page[:8], "little") == 500:
            break
        time.sleep(0.1)
    kids = _children(p.pid)
    assert len(kids) == 1
    os.kill(kids[0], signal.SIGKILL)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 1, err
    assert "SIGKILL" in err and "component F" in err and "t=0.5" in err
    meta = json.loads((out / "result.json").read_text())
    assert meta["partial"] is True and meta["rows"] == 501
    _assert_rows_to_half_second(read_csv(out / "result.csv"))


CAMPAIGN = """
[campaign]
name = "crashes"
stop_time = 1.0
step = 1e-3
timeout_s = 10

[system]
ssp = "{ssp}"

[grid]
"F.mode" = [6, 3, 4]  # the hang first: in the warmed-up child

[metrics]
error = ["D.x"]
control = ["D.x"]
state = ["D.x"]
sampled = []
"""


def test_campaign_rows_of_crashed_and_hung_runs_keep_the_time_reached(fmus, tmp_path):
    spec = tmp_path / "crashes.toml"
    spec.write_text(CAMPAIGN.format(ssp=_ssp(fmus, tmp_path, 3)))
    run_campaign(spec, tmp_path / "c", workers=1, quiet=True, report=False)
    rows = read_table(tmp_path / "c" / "results.csv")
    assert [r["status"] for r in rows] == ["failed"] * 3
    for r, what in zip(rows, ("timeout", "SIGABRT", "SIGSEGV")):
        assert what in r["error"] and "component F" in r["error"], r["error"]
        assert r["steps"] == 500 and r["t_end"] == pytest.approx(0.5, abs=1e-9)


def test_cosim_paper_runs_each_co_simulation_isolated(fmus, tmp_path, monkeypatch):
    from cosim.study import commands

    seen = {}

    def fake(out, **kw):
        seen.update(kw)
        raise SystemExit(0)

    from cosim.study import paper_fmu

    monkeypatch.setattr(paper_fmu, "run_paper_through_fmus", fake)  # imported when it runs
    from cosim.cli import main

    with pytest.raises(SystemExit):
        main(["paper", "--out", str(tmp_path / "p"), "--t-end", "0.5", "--no-figures"])
    assert isinstance(seen["runner"], commands.IsolatedRunner)
    # the runner: a crash fails the run with its rows (a fresh child for the next run), a
    # finished run keeps its child for the next one
    runner = commands.IsolatedRunner()
    try:
        res = runner(_ssp(fmus, tmp_path, 4), {"step": H}, {"stop_time": 1.0})
        assert res.status == "failed" and "SIGSEGV" in res.error
        _assert_rows_to_half_second(res.data)
        ok = _ssp(fmus, tmp_path, 0)
        first = runner(ok, {"step": H}, {"stop_time": 0.2})
        pid = runner.child.child.proc.pid
        second = runner(ok, {"step": H}, {"stop_time": 0.3, "decimate": 2})
        assert runner.child.child.proc.pid == pid
        assert first.ok and len(first.data) == 201 and second.ok and len(second.data) == 151
        direct = Master(ok, step=H).run(stop_time=0.3, decimate=2)
        assert np.array_equal(second.data, direct.data)
    finally:
        runner.close()
    assert not Path(runner.child.work).exists()


def test_a_signal_while_a_rows_message_is_handled_takes_the_interrupted_path(tmp_path):
    """Ctrl-C between ``recv`` and the bookkeeping of a ``rows`` message (here: raised while
    its count is read) is the interrupted run with what was recorded, not an escape that
    reports "nothing written"."""
    from cosim.engine.isolate import Progress, _run_in

    class Bomb:
        def __int__(self):
            raise KeyboardInterrupt

    class FakeChild:
        killed = False
        messages = [{"type": "start", "order": ["D", "F"], "t0": 0.0, "step": 1e-3,
                     "algorithm": "gauss-seidel", "timing": []},
                    {"type": "rows", "n": Bomb()}]

        def send(self, msg):
            pass

        def recv(self, deadline):
            return self.messages.pop(0)

        def kill(self):
            self.killed = True

        def tail(self):
            return ""

    child = FakeChild()
    try:
        res = _run_in(child, Progress(tmp_path / "progress"), tmp_path / "record", "s.ssp", {},
                      {}, None, None)
    except KeyboardInterrupt:
        pytest.fail("the interrupt escaped _run_in: the run would be reported as not started")
    assert child.killed and res.status == "interrupted"
    assert "interrupted (Ctrl-C or SIGTERM)" in res.error and res.order == ("D", "F")

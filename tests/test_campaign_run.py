"""Campaigns on dask: determinism over repeats and worker counts, diverging and crashing runs,
resume, the report, and an external scheduler whose worker sees none of the project's files.

Kept small: runs of 0.5 s of the paper loop (4 runs) and of a scalar test FMU (5 runs)."""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cosim.campaign.commands import add_sweep_parser
from cosim.campaign.execute import run_campaign
from cosim.campaign.spec import NONDETERMINISTIC_COLUMNS, CampaignError
from cosim.campaign.table import read_table

ROOT = Path(__file__).resolve().parents[1]
TEST_FMU = ROOT / "tests" / "fmus" / "campaign_test_abort.py"

PAPER_SPEC = """
[campaign]
name = "tiny"
seed = 11
samples = 2
stop_time = 0.5
step = 1e-3
ss_start = 0.125

[system]
paper_loop = true
fmu_dir = "{fmus}"

[fixed]
"Arm.coriolis_paper" = true

[grid]
controller = ["IT2AFSTC", "FSTC"]

[random]
"Arm.q0[1]" = {{ dist = "uniform", low = -1.5, high = 1.5 }}
d_scale = {{ dist = "loguniform", low = 0.5, high = 3.0 }}

[derived]
"Arm.d_amp[1]" = "0.6 * d_scale"
"""

# bounded, unbounded (e = 0.6 throughout), diverged (y = e^(30 t) > 100), aborted, bounded
FAULT_SPEC = """
[campaign]
name = "faults"
stop_time = 0.5
step = 1e-3

[system]
ssp = "{ssp}"

[grid]
mode = "zip"
"Test.rate" = [-1.0, 0.0, 30.0, -1.0, -2.0]
"Test.y0" = [1.0, 6.0, 1.0, 1.0, 1.0]
"Test.abort" = [false, false, false, true, false]

[metrics]
error = ["Test.e"]
control = ["Test.u"]
state = ["Test.y"]
sampled = []
"""


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> Path:
    import shutil

    from _fmu_support import built_fmus

    out = tmp_path_factory.mktemp("campaign_fmus")
    for name in ("IT2AFSTC", "FSTC", "TwoLinkArm", "Reference"):
        shutil.copy2(built_fmus() / f"{name}.fmu", out)
    return out


@pytest.fixture(scope="module")
def paper_spec(tmp_path_factory, fmus) -> Path:
    p = tmp_path_factory.mktemp("campaign_spec") / "tiny.toml"
    p.write_text(PAPER_SPEC.format(fmus=fmus))
    return p


@pytest.fixture(scope="module")
def fault_spec(tmp_path_factory) -> Path:
    from cosim.engine.ssp import System, write_ssp

    d = tmp_path_factory.mktemp("campaign_fault")
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(TEST_FMU), "-d",
                    str(d)], check=True, capture_output=True, cwd=d)
    ssp = write_ssp(d / "faults.ssp", System("Faults", {"Test": d / "CampaignTestAbort.fmu"}))
    p = d / "faults.toml"
    p.write_text(FAULT_SPEC.format(ssp=ssp))
    return p


@pytest.fixture(scope="module")
def reference(tmp_path_factory, paper_spec) -> Path:
    """The tiny paper campaign on a 2-worker LocalCluster, through the CLI handler."""
    out = tmp_path_factory.mktemp("campaign_ref") / "run"
    ap = argparse.ArgumentParser()
    add_sweep_parser(ap.add_subparsers(dest="command"))
    args = ap.parse_args(["sweep", str(paper_spec), "--out", str(out), "--workers", "2",
                          "--quiet"])
    assert args.func(args) == 0
    return out


def _table(out: Path) -> list[dict[str, str]]:
    """results.csv as strings (NaN stays comparable), wall-time columns left out."""
    with open(out / "results.csv", newline="") as f:
        rows = [{k: v for k, v in r.items() if k not in NONDETERMINISTIC_COLUMNS}
                for r in csv.DictReader(f)]
    return sorted(rows, key=lambda r: int(r["run_id"]))


def test_campaign_writes_rows_tables_and_report(reference):
    rows = read_table(reference / "results.csv")
    assert [r["run_id"] for r in rows] == [0, 1, 2, 3]
    assert [r["controller"] for r in rows] == ["IT2AFSTC", "IT2AFSTC", "FSTC", "FSTC"]
    assert all(r["status"] in ("bounded", "unbounded") for r in rows)
    assert all(r["steps"] == 500 and r["t_end"] == 0.5 for r in rows)
    assert all(r["rms_e_ss"] > 0 and r["chattering_ss"] >= 0 for r in rows)
    assert rows[0]["Arm.q0[1]"] == rows[2]["Arm.q0[1]"]  # paired draws
    import numpy as np

    with np.load(reference / "results.npz") as z:
        table = z["table"]
    assert list(table["run_id"]) == [0, 1, 2, 3]
    assert np.allclose(table["rms_e_ss"], [r["rms_e_ss"] for r in rows])
    meta = json.loads((reference / "campaign.json").read_text())
    assert meta["complete"] and meta["counts"]["failed"] == 0
    report = (reference / "report.md").read_text()
    assert "## Robustness" in report and "| IT2AFSTC | 2 |" in report
    for fig in ("fig_rms_e_ss.png", "fig_chattering.png", "fig_status.png",
                "fig_error_vs_params.png"):
        assert (reference / fig).stat().st_size > 1000


def test_same_table_when_run_again_and_with_one_worker(reference, paper_spec, tmp_path):
    run_campaign(paper_spec, tmp_path / "w1", workers=1, quiet=True, report=False)
    assert _table(tmp_path / "w1") == _table(reference)


def test_diverging_and_aborting_runs_become_rows(fault_spec, tmp_path):
    meta = run_campaign(fault_spec, tmp_path / "f", workers=2, quiet=True, report=True)
    rows = read_table(tmp_path / "f" / "results.csv")
    assert [r["status"] for r in rows] == ["bounded", "unbounded", "diverged", "failed",
                                           "bounded"]
    assert "SIGABRT" in rows[3]["error"]
    assert rows[2]["t_end"] < 0.5 and "100" in rows[2]["error"]
    assert meta["complete"] and meta["counts"] == {"bounded": 2, "unbounded": 1,
                                                   "diverged": 1, "failed": 1}
    assert (tmp_path / "f" / "logs" / "run_3.log").is_file()
    # the same again gives the same table (the crash is attributed to the same run)
    run_campaign(fault_spec, tmp_path / "g", workers=1, quiet=True, report=False)
    assert _table(tmp_path / "g") == _table(tmp_path / "f")


def test_resume_continues_and_refuses_a_changed_spec(reference, paper_spec, tmp_path):
    out = tmp_path / "r"
    part = run_campaign(paper_spec, out, workers=1, quiet=True, report=False, max_runs=2)
    assert not part["complete"] and len(read_table(out / "results.csv")) == 2
    with pytest.raises(CampaignError, match="--resume"):
        run_campaign(paper_spec, out, workers=1, quiet=True, report=False)
    # an interrupted write leaves a partial last line: it is dropped and the run redone
    with open(out / "results.csv", "a") as f:
        f.write("3,FSTC,0.1")
    done = run_campaign(paper_spec, out, workers=1, quiet=True, report=False, resume=True)
    assert done["complete"] and done["new_runs"] == 2
    assert _table(out) == _table(reference)
    changed = tmp_path / "changed.toml"
    changed.write_text(paper_spec.read_text().replace("seed = 11", "seed = 12"))
    with pytest.raises(CampaignError, match="hash changed"):
        run_campaign(changed, out, workers=1, quiet=True, report=False, resume=True)


def _wait_for(path: Path, timeout: float = 60.0) -> None:
    t0 = time.monotonic()
    while not path.exists():
        if time.monotonic() - t0 > timeout:
            raise TimeoutError(f"{path} did not appear")
        time.sleep(0.1)


def test_external_scheduler_worker_gets_fmus_as_bytes(reference, paper_spec, tmp_path):
    dask = Path(sys.executable).with_name("dask")
    sched_dir = tmp_path / "scheduler"
    worker_dir = tmp_path / "elsewhere"  # the worker's cwd: no project files, no FMUs
    sched_dir.mkdir()
    worker_dir.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH",)}
    sfile = sched_dir / "scheduler.json"
    procs = []
    try:
        procs.append(subprocess.Popen(
            [str(dask), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
             "--scheduler-file", str(sfile)], cwd=sched_dir, env=env,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        _wait_for(sfile)
        address = json.loads(sfile.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        procs.append(subprocess.Popen(
            [str(dask), "worker", address, "--host", "127.0.0.1", "--nthreads", "1",
             "--nworkers", "1", "--no-dashboard", "--local-directory", str(worker_dir)],
            cwd=worker_dir, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        from distributed import Client

        with Client(address, timeout="30s") as c:
            c.wait_for_workers(1, timeout=60)
        out = tmp_path / "remote"
        meta = run_campaign(paper_spec, out, scheduler=address, quiet=True, report=False)
        assert meta["complete"]
        assert _table(out) == _table(reference)
        # the FMUs reached the worker as bytes, written once into its own local directory
        written = sorted(p.name for p in worker_dir.rglob("cosim-fmus/*.fmu"))
        assert len(written) == 4
        assert all(len(n) == len("0" * 64 + ".fmu") for n in written)
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
        shutil.rmtree(worker_dir, ignore_errors=True)

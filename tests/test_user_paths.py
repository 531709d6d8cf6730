"""Every path a user types works from any folder (issue 20).

Each command is run as a user types it: the ``cosim`` console script of this venv, in a
subprocess whose working folder is a fresh temporary folder with a space and non-ASCII
characters in its name, with relative paths (themselves with spaces and non-ASCII names), and
paths inside a spec resolved against the spec's own folder. Before, the isolating child of
``cosim run`` started in a temporary folder: ``cosim run ssp/X.ssp`` said "no such file or
folder" and exited 2.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from _fmu_support import built_fmus
from fmus.build_test_fmus import build_all

from cosim.engine.ssp import System, write_ssp

COSIM = Path(sys.executable).parent / "cosim"
PAPER_FMUS = ("IT2AFSTC", "FSTC", "FSMC", "TwoLinkArm", "Reference")
SPEC = """
[campaign]
name = "paths"
stop_time = 0.1
step = 1e-3

[system]
ssp = "../plant ü/sys ü.ssp"

[grid]
"D.k" = [1.0, 2.0]

[metrics]
error = ["D.x"]
control = ["D.x"]
state = ["D.x"]
sampled = []
"""


@pytest.fixture(scope="module")
def home(tmp_path_factory) -> Path:
    """A user's folder: ``plant ü/`` (an SSP and a C FMU), ``specs ü/`` (a campaign spec
    naming ``../plant ü/sys ü.ssp``)."""
    fmus = build_all(tmp_path_factory.getbasetemp() / "master_test_fmus")
    h = tmp_path_factory.mktemp("user") / "my dir ü é"
    (h / "plant ü").mkdir(parents=True)
    shutil.copy(fmus["CDahlquist"], h / "plant ü" / "c ü.fmu")
    write_ssp(h / "plant ü" / "sys ü.ssp",
              System(name="s", components={"D": fmus["Dahlquist"]}, stop_time=1.0))
    (h / "specs ü").mkdir()
    (h / "specs ü" / "c ü.toml").write_text(SPEC, encoding="utf-8")
    return h


def cosim(home: Path, *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    r = subprocess.run([str(COSIM), *args], cwd=str(home), capture_output=True, text=True,
                       timeout=timeout)
    assert "no such file" not in r.stderr.lower(), r.stderr
    return r


def test_run_relative_and_absolute(home):
    r = cosim(home, "run", "plant ü/sys ü.ssp", "--stop-time", "0.2", "--step", "1e-3",
              "--out", "runs/x ü")
    assert r.returncode == 0, r.stderr
    assert json.loads((home / "runs" / "x ü" / "result.json").read_text())["rows"] == 201
    r = cosim(home, "run", str(home / "plant ü" / "sys ü.ssp"), "--stop-time", "0.1",
              "--step", "1e-3", "--out", str(home / "runs" / "abs é"), "--quiet")
    assert r.returncode == 0, r.stderr
    assert (home / "runs" / "abs é" / "result.csv").is_file()


def test_validate_and_plot(home):
    r = cosim(home, "validate", "plant ü/c ü.fmu")
    assert r.returncode == 0 and "plant ü/c ü.fmu: OK" in r.stdout, r.stdout + r.stderr
    cosim(home, "run", "plant ü/sys ü.ssp", "--stop-time", "0.1", "--step", "1e-3", "--out",
          "runs/p ü", "--quiet")
    r = cosim(home, "plot", "runs/p ü/result.csv", "D.x", "--out", "figs ü/x é.png")
    assert r.returncode == 0, r.stderr
    assert (home / "figs ü" / "x é.png").stat().st_size > 1000


def test_sweep_resolves_the_spec_paths_against_the_spec(home):
    r = cosim(home, "sweep", "specs ü/c ü.toml", "--out", "camp ü", "--workers", "1",
              "--quiet", "--no-report")
    assert r.returncode == 0, r.stderr
    meta = json.loads((home / "camp ü" / "campaign.json").read_text())
    assert meta["complete"] and meta["counts"]["bounded"] + meta["counts"]["unbounded"] == 2


def test_crosscheck(home):
    r = cosim(home, "crosscheck", "plant ü/sys ü.ssp", "--stop-time", "0.05", "--host",
              "fmpy-container")
    assert r.returncode == 0, r.stderr
    assert "| fmpy-container | jacobi | ok | 0 |" in r.stdout


@pytest.fixture(scope="module")
def paper_fmus(home) -> str:
    d = home / "fmus ü"
    d.mkdir(exist_ok=True)
    for n in PAPER_FMUS:
        shutil.copy(built_fmus() / f"{n}.fmu", d / f"{n}.fmu")
    return "fmus ü"


def test_paper_and_fmi_cross_check(home, paper_fmus):
    r = cosim(home, "paper", "--fmu-dir", paper_fmus, "--out", "paper ü", "--t-end", "0.2",
              "--no-presets", "--no-figures", "--quiet")
    assert r.returncode == 0, r.stderr
    assert (home / "paper ü" / "report.md").is_file()
    assert not list((home / paper_fmus).glob("*.tmp"))  # nothing rebuilt or left behind
    r = cosim(home, "fmi-cross-check", "--out", "xc ü", "--fmu-dir", paper_fmus, "--only",
              "Reference", "--t-end", "0.1")
    assert r.returncode == 0, r.stderr
    assert list((home / "xc ü").rglob("Reference_ref.csv"))

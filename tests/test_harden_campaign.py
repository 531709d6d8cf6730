"""Campaign faults: one fmi2Fatal never poisons a worker, --resume refuses other FMUs and
redoes poisoned rows, one campaign per folder, damaged tables named, atomic campaign.json."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from cosim.campaign.execute import _campaign_lock, run_campaign
from cosim.campaign.spec import CampaignError
from cosim.campaign.table import read_table

ROOT = Path(__file__).resolve().parents[1]
TEST_FMU = ROOT / "tests" / "fmus" / "campaign_test_abort.py"

SPEC = """
[campaign]
name = "fatal"
stop_time = 0.2
step = 1e-3

[system]
ssp = "{ssp}"

[grid]
mode = "zip"
"Test.fatal" = [false, true, false, false]
"Test.y0" = [1.0, 1.0, 1.0, 2.0]

[metrics]
error = ["Test.e"]
control = ["Test.u"]
state = ["Test.y"]
sampled = []
"""


def _build(d: Path, rate: float = -1.0) -> Path:
    from cosim.engine.ssp import System, write_ssp

    d.mkdir(parents=True, exist_ok=True)
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(TEST_FMU), "-d",
                    str(d)], check=True, capture_output=True, cwd=d)
    ssp = write_ssp(d / "fatal.ssp", System("Fatal", {"Test": d / "CampaignTestAbort.fmu"},
                                            parameters={"Test.rate": rate}))
    spec = d / "fatal.toml"
    spec.write_text(SPEC.format(ssp=ssp))
    return spec


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    d = tmp_path_factory.mktemp("harden_campaign")
    spec = _build(d / "a")
    out = d / "out"
    meta = run_campaign(spec, out, workers=1, quiet=True, report=False)
    return spec, out, meta


def test_one_fatal_never_poisons_the_worker(campaign):
    _, out, meta = campaign
    rows = read_table(out / "results.csv")
    assert [r["status"] for r in rows] == ["bounded", "failed", "bounded", "bounded"]
    assert "Fatal" in rows[1]["error"]
    assert "cannot be used again" not in " ".join(str(r["error"]) for r in rows)
    assert meta["complete"]
    assert not list(out.glob(".campaign.json.*"))  # written atomically, nothing left over


def test_resume_redoes_poisoned_rows(campaign, tmp_path):
    spec, out, _ = campaign
    copy = tmp_path / "out"
    copy.mkdir()
    for f in ("campaign.json", "results.csv"):
        (copy / f).write_bytes((out / f).read_bytes())
    with open(copy / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    rows[2]["status"] = "failed"
    rows[2]["error"] = ("component Test: its FMU returned fmi2Fatal in an earlier run and "
                        "cannot be used again in this process")
    with open(copy / "results.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    meta = run_campaign(spec, copy, workers=1, quiet=True, report=False, resume=True)
    assert meta["new_runs"] == 1
    assert [r["status"] for r in read_table(copy / "results.csv")] == \
        ["bounded", "failed", "bounded", "bounded"]


def test_resume_with_other_fmus_is_refused(campaign, tmp_path):
    spec, out, _ = campaign
    other = _build(tmp_path / "b", rate=-2.0)  # same spec text, another system/FMU set
    other.write_text(spec.read_text().replace(str(spec.parent), str(other.parent)))
    before = (out / "results.csv").read_bytes(), (out / "campaign.json").read_bytes()
    with pytest.raises(CampaignError, match="the FMUs differ|hash changed"):
        run_campaign(other, out, workers=1, quiet=True, report=False, resume=True)
    assert ((out / "results.csv").read_bytes(), (out / "campaign.json").read_bytes()) == before


def test_fmu_change_alone_is_refused_on_resume(campaign, tmp_path):
    spec, out, _ = campaign
    copy = tmp_path / "out"
    copy.mkdir()
    for f in ("campaign.json", "results.csv"):
        (copy / f).write_bytes((out / f).read_bytes())
    meta = json.loads((copy / "campaign.json").read_text())
    meta["fmu_hashes"]["ssp"]["Test"] = "0" * 64
    (copy / "campaign.json").write_text(json.dumps(meta))
    with pytest.raises(CampaignError, match="the FMUs differ .*system\\(s\\) ssp"):
        run_campaign(spec, copy, workers=1, quiet=True, report=False, resume=True)


def test_two_campaigns_in_one_folder_are_refused(campaign, tmp_path):
    spec, _, _ = campaign
    out = tmp_path / "busy"
    out.mkdir()
    with _campaign_lock(out):
        with pytest.raises(CampaignError, match="in use by another campaign"):
            run_campaign(spec, out, workers=1, quiet=True, report=False)
    assert not (out / "results.csv").exists()


@pytest.mark.parametrize("bad, what", [(b"\x00", "NUL byte"), (b"\xff\xfe", "not valid UTF-8")])
def test_damaged_table_is_refused_naming_file_and_line(campaign, tmp_path, bad, what):
    spec, out, _ = campaign
    copy = tmp_path / "out"
    copy.mkdir()
    (copy / "campaign.json").write_bytes((out / "campaign.json").read_bytes())
    lines = (out / "results.csv").read_bytes().split(b"\n")
    lines[2] = lines[2][:5] + bad + lines[2][5:]
    (copy / "results.csv").write_bytes(b"\n".join(lines))
    with pytest.raises(CampaignError, match=f"results.csv: line 3 .*{what}"):
        run_campaign(spec, copy, workers=1, quiet=True, report=False, resume=True)

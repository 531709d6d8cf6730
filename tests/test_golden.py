"""Golden numbers: a 2 s paper study and a campaign row pinned, with a report of what moved.

``tests/golden/paper_2s.json`` (regenerate: ``.venv/bin/python tests/golden_runs.py
regenerate``) holds every metric of the five paper runs; a failure lists each number that
moved as ``run, metric, joint: old, new``. A one-run campaign of the same IT2-AFSTC run through
the FMUs must give the row that ``compute_metrics`` gives on that run (exactly: the FMUs equal
the in-process loop bit for bit) and the golden numbers.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from golden_runs import (
    METRIC_KEYS,
    REGENERATE,
    RTOL,
    RUN_NAMES,
    SS_START,
    T_END,
    compute_paper_metrics,
    load_golden,
    moved,
)


@pytest.fixture(scope="module")
def golden():
    doc = load_golden()
    assert doc["t_end"] == T_END and doc["ss_start"] == SS_START and doc["rtol"] == RTOL
    return doc["metrics"]


def test_golden_file_covers_every_run_metric_and_joint(golden):
    assert tuple(golden) == RUN_NAMES
    for run, m in golden.items():
        assert tuple(m) == METRIC_KEYS, run
        for key, vals in m.items():
            assert len(vals) == 2 and all(math.isfinite(v) for v in vals), (run, key, vals)


def test_paper_study_2s_matches_the_golden_numbers(golden):
    lines = moved(golden, compute_paper_metrics())
    assert not lines, (f"{len(lines)} golden numbers moved (if intended, regenerate with "
                       f"`{REGENERATE}` and review):\n" + "\n".join(lines))


def test_the_report_names_the_number_that_moved(golden):
    new = copy.deepcopy(golden)
    new["FSMC"]["tv_u_per_s_ss"][1] *= 1 + 3e-9
    new["IT2-AFSTC"]["rms_e_ss"][0] = float("nan")
    new["FSTC"]["iae"][0] *= 1 + 0.5e-9  # within tolerance: not reported
    del new["FSTC-high"]["peak_u"]
    lines = moved(golden, new)
    assert len(lines) == 3, lines
    old = golden["FSMC"]["tv_u_per_s_ss"][1]
    assert lines[0].startswith(f"run FSMC, metric tv_u_per_s_ss, joint 2: old {old!r}, new "
                               f"{new['FSMC']['tv_u_per_s_ss'][1]!r}"), lines
    assert lines[1] == "run FSTC-high, metric peak_u: missing from the new results", lines
    assert lines[2].startswith("run IT2-AFSTC, metric rms_e_ss, joint 1: old ") and "nan" in \
        lines[2], lines
    assert moved(golden, copy.deepcopy(golden)) == []


CAMPAIGN_SPEC = """
[campaign]
name = "golden-row"
stop_time = {t_end}
step = 1e-3
ss_start = {ss_start}

[system]
paper_loop = true
fmu_dir = "{fmus}"

[fixed]
"Arm.coriolis_paper" = true

[grid]
controller = ["IT2AFSTC"]
"""


@pytest.mark.fmu
def test_campaign_row_equals_compute_metrics_of_the_same_run_and_the_golden(golden, tmp_path):
    from _fmu_support import built_fmus

    from cosim.campaign.execute import run_campaign
    from cosim.campaign.table import read_table
    from cosim.study.inprocess import run_closed_loop
    from cosim.study.metrics import compute_metrics
    from fmu_controller.controllers import paper_config
    from fmu_plant.arm import ArmParams

    spec = tmp_path / "golden_row.toml"
    spec.write_text(CAMPAIGN_SPEC.format(t_end=T_END, ss_start=SS_START, fmus=built_fmus()))
    meta = run_campaign(spec, tmp_path / "out", workers=1, quiet=True, report=False)
    assert meta["complete"], meta
    (row,) = read_table(tmp_path / "out" / "results.csv")
    assert row["status"] == "bounded" and row["steps"] == round(T_END / 1e-3), row
    # the same run in-process: rows aligned by construction (x(t_k), x_d(t_k), u_k)
    traj = run_closed_loop(paper_config("IT2-AFSTC"), arm_params=ArmParams(coriolis="paper"),
                           h=1e-3, t_end=T_END)
    assert len(traj) == round(T_END / 1e-3)
    ref = compute_metrics(traj.time, traj.e, traj.u, 1e-3, ss_start=SS_START)
    got = {k: [row[f"{k}[{j}]"] for j in (1, 2)] for k in METRIC_KEYS}
    lines = moved({"IT2-AFSTC": ref}, {"IT2-AFSTC": got}, rtol=0.0)
    assert not lines, "campaign row vs compute_metrics of the same run:\n" + "\n".join(lines)
    lines = moved({"IT2-AFSTC": golden["IT2-AFSTC"]}, {"IT2-AFSTC": got})
    assert not lines, "campaign row vs the golden numbers:\n" + "\n".join(lines)
    # the combined columns are the documented combinations of the joints
    assert row["rms_e_ss"] == pytest.approx(float(np.sqrt(np.mean(np.square(got["rms_e_ss"])))),
                                            rel=1e-15)

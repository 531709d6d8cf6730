"""``cosim paper`` through the FMUs: stale builds, the SSP, and equality with the in-process run."""

from __future__ import annotations

import importlib
import json

import numpy as np
import pytest

from cosim.study.experiments import PAPER_RUNS, run_paper_in_process
from cosim.study.paper_fmu import load_build_script, paper_parameters, run_paper_through_fmus

RUNS = tuple(r for r in PAPER_RUNS if r.name in ("IT2-AFSTC", "FSMC-high"))
NAMES = ["IT2AFSTC", "FSMC", "TwoLinkArm", "Reference"]


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    """The suite's build copied in but for the Reference FMU, which is missing and so built."""
    import shutil

    from _fmu_support import built_fmus

    d = tmp_path_factory.mktemp("paper_fmus")
    for name in NAMES[:-1]:
        shutil.copy2(built_fmus() / f"{name}.fmu", d)
    built = load_build_script().ensure_built(d, NAMES)
    assert [p.name for p in built] == ["Reference.fmu"]
    return d


def test_up_to_date_fmus_are_not_rebuilt_and_stale_ones_are(fmu_dir, monkeypatch):
    build = load_build_script()
    assert build.ensure_built(fmu_dir, NAMES) == []
    impl = importlib.import_module(build.ensure_built.__module__)  # the cache's own module
    real = impl.source_hash
    monkeypatch.setattr(impl, "source_hash",
                        lambda name: "0" * 64 if name == "Reference" else real(name))
    assert [p.name for p in build.ensure_built(fmu_dir, NAMES)] == ["Reference.fmu"]


def test_high_gain_runs_set_their_gains_as_parameters():
    high = next(r for r in PAPER_RUNS if r.name == "FSMC-high")
    p = paper_parameters(high)
    assert p["Controller.mu[1]"] == 5.0 and p["Controller.mu[2]"] == 7.0
    assert p["Arm.coriolis_paper"] is True and p["Arm.q0[1]"] == 1.2


def test_fmu_study_equals_the_in_process_study(fmu_dir, tmp_path):
    fmu = run_paper_through_fmus(tmp_path / "fmu", t_end=1.5, ss_start=0.5, runs=RUNS,
                                 fmu_dir=fmu_dir, figures=False)
    inproc = run_paper_in_process(tmp_path / "inproc", t_end=1.5, ss_start=0.5, runs=RUNS,
                                  figures=False)
    assert fmu["rebuilt"] == []
    saved = json.loads((tmp_path / "fmu" / "metrics.json").read_text())
    for run in RUNS:
        a, b = saved[run.name], inproc["metrics"][run.name]
        assert a["status"] == "ok" and a["rows"] == b["rows"] == 1500
        assert a["steps_per_s"] > 0 and a["wall_s"] > 0
        for key in ("rms_e", "rms_e_ss", "max_e_ss", "iae", "tv_u", "tv_u_per_s_ss", "peak_u",
                    "chattering_ss"):
            assert a[key] == b[key], (run.name, key, a[key], b[key])  # bit for bit
    for run in RUNS:  # one complete SSP per run
        assert (tmp_path / "fmu" / f"paper_{run.name}.ssp").is_file()
    a = np.loadtxt(tmp_path / "fmu" / "IT2-AFSTC.csv", delimiter=",", skiprows=1)
    b = np.loadtxt(tmp_path / "inproc" / "IT2-AFSTC.csv", delimiter=",", skiprows=1)
    assert a.shape == b.shape == (1500, a.shape[1]), (a.shape, b.shape)
    np.testing.assert_array_equal(a, b)
    assert "FMUs under cosim.master" in (tmp_path / "fmu" / "report.md").read_text()

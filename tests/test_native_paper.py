"""``cosim paper --native``: the paper's study through the native FMUs (built when missing or
stale) gives the metrics of the pythonfmu FMUs' run and of the in-process run within 1e-6
relative on a short horizon."""

from __future__ import annotations

import io
import json
import zipfile

import numpy as np
import pytest

from cosim.cli import main as cosim_main
from cosim.study.experiments import PAPER_RUNS, run_paper_in_process
from cosim.study.paper_fmu import load_build_script, run_paper_through_fmus
from fmu_export import native_cache

pytestmark = pytest.mark.fmu
NAMES = ["IT2AFSTC", "FSTC", "FSMC", "TwoLinkArm", "Reference"]
PRESET_FMUS = ["IT2AFSTCsmooth", "IT2AFSTCsmoothnoise", "IT2AFSTCrobustG"]
T_END, SS_START = 2.0, 0.5
METRICS = ("rms_e", "rms_e_ss", "max_e_ss", "iae", "tv_u", "tv_u_per_s_ss", "peak_u",
           "chattering_ss")


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    """The suite's builds copied in (fresh: nothing rebuilt) but for the native Reference,
    which is missing and so built here."""
    import shutil

    from _fmu_support import built_fmus
    from _native_support import native_fmus

    d = tmp_path_factory.mktemp("native_paper_fmus")
    (d / "native").mkdir()
    for n in NAMES + PRESET_FMUS:
        shutil.copy2(built_fmus() / f"{n}.fmu", d)
        if n != "Reference":
            shutil.copy2(native_fmus() / "native" / f"{n}.fmu", d / "native")
    assert load_build_script().ensure_built(d, NAMES + PRESET_FMUS) == []
    assert native_cache.ensure_native_built(d, NAMES) == [d / "native" / "Reference.fmu"]
    return d


def test_fresh_native_fmus_are_not_rebuilt_and_stale_ones_are(fmu_dir, monkeypatch):
    assert native_cache.native_outdated(fmu_dir, NAMES) == []
    real = native_cache.native_sources

    def fake(name, md, fmi_version, config=None):
        files, digest = real(name, md, fmi_version, config)
        return files, ("0" * 64 if name == "Reference" else digest)

    monkeypatch.setattr(native_cache, "native_sources", fake)
    assert native_cache.native_outdated(fmu_dir, NAMES) == ["Reference"]


def test_a_pythonfmu_fmu_is_not_taken_for_a_native_one(fmu_dir):
    assert native_cache.recorded_source_hash(fmu_dir / "Reference.fmu") is None
    assert native_cache.recorded_source_hash(fmu_dir / "native" / "Reference.fmu")
    assert native_cache.recorded_source_hash(fmu_dir / "no_such.fmu") is None


def test_native_study_equals_pythonfmu_and_in_process_studies(fmu_dir, tmp_path):
    nat = run_paper_through_fmus(tmp_path / "native", t_end=T_END, ss_start=SS_START,
                                 fmu_dir=fmu_dir, native=True, figures=False)
    py = run_paper_through_fmus(tmp_path / "python", t_end=T_END, ss_start=SS_START,
                                fmu_dir=fmu_dir, figures=False)
    inproc = run_paper_in_process(tmp_path / "inproc", t_end=T_END, ss_start=SS_START,
                                  figures=False)
    assert nat["rebuilt"] == []
    saved = json.loads((tmp_path / "native" / "metrics.json").read_text())
    assert sorted(saved) == sorted(r.name for r in PAPER_RUNS)
    worst = 0.0
    for run in PAPER_RUNS:
        a = saved[run.name]
        assert a["status"] == "ok", a
        for other in (py["metrics"][run.name], inproc["metrics"][run.name]):
            assert a["rows"] == other["rows"] == int(round(T_END * 1e3))
            for key in METRICS:
                x, y = np.asarray(a[key], float), np.asarray(other[key], float)
                np.testing.assert_allclose(x, y, rtol=1e-6, atol=1e-12,
                                           err_msg=f"{run.name} {key}")
                worst = max(worst, float(np.max(np.abs(x - y) / np.maximum(np.abs(y),
                                                                           1e-300))))
    print(f"native study vs pythonfmu / in-process, {T_END} s: max relative metric "
          f"difference {worst:.3g}")
    # the native study ran the native FMUs: its SSPs hold them
    with zipfile.ZipFile(tmp_path / "native" / "paper_IT2-AFSTC.ssp") as z:
        fmu = z.read("resources/Controller.fmu")
    with zipfile.ZipFile(io.BytesIO(fmu)) as z:
        names = z.namelist()
    assert "binaries/linux64/IT2AFSTC.so" in names and "sources/fmi2_glue.c" in names
    assert "native FMUs" in (tmp_path / "native" / "report.md").read_text()


def test_cli_paper_native_runs_the_presets_too(fmu_dir, tmp_path, capsys):
    """``cosim paper --native``: the paper's runs and the presets beyond the paper, each
    preset through its own native FMU, with the in-process run's metrics."""
    from cosim.study.experiments import BEYOND_PAPER_RUNS

    rc = cosim_main(["paper", "--native", "--fmu-dir", str(fmu_dir), "--out",
                     str(tmp_path / "out"), "--t-end", "0.5", "--ss-start", "0.1",
                     "--no-figures", "--quiet"])
    assert rc == 0, capsys.readouterr()
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert sorted(metrics) == sorted(r.name for r in PAPER_RUNS + BEYOND_PAPER_RUNS)
    assert all(m["status"] == "ok" for m in metrics.values())
    inproc = run_paper_in_process(tmp_path / "inproc", t_end=0.5, ss_start=0.1,
                                  runs=BEYOND_PAPER_RUNS, figures=False)["metrics"]
    for run in BEYOND_PAPER_RUNS:
        for key in METRICS:
            np.testing.assert_allclose(metrics[run.name][key], inproc[run.name][key],
                                       rtol=1e-6, atol=1e-12, err_msg=f"{run.name} {key}")
    with zipfile.ZipFile(tmp_path / "out" / "paper_IT2-AFSTC-smooth.ssp") as z:
        controller = io.BytesIO(z.read("resources/Controller.fmu"))
    assert "sources/fmi2_glue.c" in zipfile.ZipFile(controller).namelist()  # the native one
    assert "beyond the paper" in (tmp_path / "out" / "report.md").read_text()


def test_cli_paper_native_refuses_in_process(tmp_path, capsys):
    rc = cosim_main(["paper", "--native", "--in-process", "--out", str(tmp_path / "o")])
    assert rc != 0
    assert "--native" in capsys.readouterr().err

"""``cosim tune`` (issue 22): a short tuning end to end through the console script from a user's
folder (relative paths), best.toml read back and built, resume extending the budget, the
recovery of interrupted trials, spec errors naming file and key, the validation draws apart
from the search's. Runs of 0.5 s of the paper's arm with a noisy sensor, 2 draws, 1 worker."""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import tomllib
from _fmu_support import built_fmus

from cosim.tune.spec import TuneError, load_tune_spec
from fmu_controller.declaration import ARM_INTERFACE
from fmu_controller.toml_config import read_controller_toml

ROOT = Path(__file__).resolve().parents[1]
COSIM = str(Path(sys.executable).with_name("cosim"))

SPEC = """
[tune]
system = "paper"
controller = "{controller}"
fmu_dir = "my fmus"
stop_time = 0.5
step = 1e-3
ss_start = 0.2
trials = 50
draws = 2
validation_draws = 2
seed = 5

[tune.space]
{space}

[tune.random]
"Arm.q0[1]" = {{ dist = "uniform", low = -0.3, high = 0.3 }}
d_scale = {{ dist = "uniform", low = 0.5, high = 1.5 }}

[tune.derived]
"Arm.d_amp[1]" = "0.6 * d_scale"

[tune.sensor]
noise_std = [2e-4, 2e-4, 1e-3, 1e-3]

[tune.goal]
baseline = "FSTC"
tracking_ratio = 3.0
chattering_ratio = 1.0
"""
SPACE = 'lam = [2.0, 20.0, "log"]\ns_radius = [0.05, 2.0, "log"]'


def _folder(tmp: Path, controller: str = "IT2AFSTC", space: str = SPACE) -> Path:
    (tmp / "my fmus").mkdir(exist_ok=True)
    for n in ("IT2AFSTC", "FSTC", "TwoLinkArm", "Reference", "Sensor"):
        if not (tmp / "my fmus" / f"{n}.fmu").is_file():
            shutil.copy(built_fmus() / f"{n}.fmu", tmp / "my fmus")
    (tmp / "spec.toml").write_text(SPEC.format(controller=controller, space=space))
    return tmp


def _csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def tuned(tmp_path_factory) -> Path:
    """Two trials through the console script, run from the user's folder."""
    d = _folder(tmp_path_factory.mktemp("tune"))
    proc = subprocess.run([COSIM, "tune", "spec.toml", "--out", "out", "--workers", "1",
                           "--trials", "2", "--quiet"], cwd=d, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return d


def test_a_short_tuning_writes_trials_best_validation_and_report(tuned):
    out = tuned / "out"
    rows = _csv(out / "trials.csv")
    assert [r["trial"] for r in rows] == ["0", "1"]
    assert rows[0]["start"] == "true" and rows[1]["start"] == "false"
    # trial 0 is the starting IT2AFSTC itself: the FMU's own lambda and s_range
    assert float(rows[0]["lambda[1]"]) == 5.0 and float(rows[0]["s_range"]) == 1.0
    assert all(r["state"] == "COMPLETE" and r["d0_status"] and r["d1_status"] for r in rows)
    assert 2.0 <= float(rows[1]["lambda[2]"]) <= 20.0
    info = json.loads((out / "tune.json").read_text())
    assert info["best_trial"] in (0, 1) and set(info["best_params"]) == {
        "lambda[1]", "lambda[2]", "s_range"}
    report = (out / "report.md").read_text()
    assert "## Validation: 2 fresh draws" in report and "| baseline (FSTC) |" in report
    assert "![tracking against chattering](fig_front.png)" in report
    assert (out / "fig_front.png").stat().st_size > 10_000
    # the validation's measures are the ratios of the runs' own metrics to FSTC's
    val = _csv(out / "validation.csv")
    base = {r["draw"]: r for r in val if r["controller"].startswith("baseline")}
    tuned_rows = [r for r in val if r["controller"].startswith("tuned")]
    assert len(tuned_rows) == 2 and len(base) == 2
    for r in tuned_rows:
        b = base[r["draw"]]
        want = max(float(r[f"rms_e_ss[{i}]"]) / float(b[f"rms_e_ss[{i}]"]) for i in (1, 2))
        assert math.isclose(float(r["tracking"]), want, rel_tol=1e-12)
        assert r["noise_seed"] == b["noise_seed"]  # paired: the same noise for both


def test_best_toml_is_a_controller_toml_that_builds(tuned):
    from cosim.engine.ssp import fmu_parameters
    from fmu_controller.toml_config import load_controller_toml

    best = json.loads((tuned / "out" / "tune.json").read_text())["best_params"]
    ct = load_controller_toml(tuned / "out" / "best.toml")
    assert ct.config.lam == (best["lambda[1]"], best["lambda[2]"])
    assert ct.config.s_radius == (best["s_range"], best["s_range"])
    assert ct.config.reaching == "fuzzy_super_twisting" and ct.interface.control == (
        "u[1]", "u[2]")
    trial = json.loads((tuned / "out" / "tune.json").read_text())["best_trial"]
    assert ct.description.startswith(f"Tuned by cosim tune (trial {trial}) from IT2AFSTC")
    proc = subprocess.run([sys.executable, str(ROOT / "build_fmus.py"), "--config",
                           "out/best.toml", "--name", "TunedArm", "--out", "built",
                           "--no-reference"], cwd=tuned, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    params = fmu_parameters(tuned / "built" / "TunedArm.fmu")
    assert params["lambda[2]"][1] == best["lambda[2]"]
    assert params["s_range[1]"][1] == best["s_range"]


def test_resume_extends_the_budget_and_keeps_every_trial(tuned):
    from distributed import Client

    from cosim.tune.tuner import run_tune

    out = tuned / "out"
    before = (out / "trials.csv").read_text().splitlines()
    spec = load_tune_spec(tuned / "spec.toml")
    with pytest.raises(TuneError, match="already holds a tuning.*--resume"):
        run_tune(spec, out, trials=3, quiet=True)
    with Client(processes=False, n_workers=1, threads_per_worker=1,
                dashboard_address=":0") as client:
        info = run_tune(spec, out, resume=True, trials=3, quiet=True, client=client)
    after = (out / "trials.csv").read_text().splitlines()
    assert len(after) == 4 and info["timing"]["trials_run"] == 1
    assert after[1:3] == before[1:3]  # the first two trials as they were (not run again)


def test_interrupted_trials_are_asked_again(tmp_path):
    import optuna

    from cosim.tune.search import open_study
    from cosim.tune.space import Dimension

    spec = load_tune_spec(_folder(tmp_path) / "spec.toml")
    dims = [Dimension("lambda[1]", "lam", 2.0, 20.0, True, 5.0)]
    study = open_study(tmp_path, spec, dims, 1, False, {"tuned": "h"})
    dist = {"lambda[1]": optuna.distributions.FloatDistribution(2.0, 20.0, log=True)}
    running = study.ask(dist)  # interrupted here: asked, never told
    assert running.params == {"lambda[1]": 5.0}
    study = open_study(tmp_path, spec, dims, 1, True, {"tuned": "h"})
    states = [t.state.name for t in study.get_trials()]
    assert states == ["FAIL", "WAITING"]
    again = study.ask(dist)
    assert again.params == {"lambda[1]": 5.0} and again.user_attrs["requeued_from"] == 0
    with pytest.raises(TuneError, match="FMUs changed"):
        open_study(tmp_path, spec, dims, 1, True, {"tuned": "other"})
    with pytest.raises(TuneError, match=r"already holds a tuning \(study.journal\)"):
        open_study(tmp_path, spec, dims, 1, False, {"tuned": "h"})


def test_an_earlier_sqlite_study_resumes_in_its_own_storage(tmp_path):
    """A folder tuned before the journal (``study.db``) resumes there; no journal appears."""
    import optuna

    from cosim.tune.search import open_study
    from cosim.tune.space import Dimension

    spec = load_tune_spec(_folder(tmp_path) / "spec.toml")
    dims = [Dimension("lambda[1]", "lam", 2.0, 20.0, True, 5.0)]
    old = optuna.create_study(study_name="cosim-tune", storage=f"sqlite:///{tmp_path}/study.db")
    old.set_user_attr("spec_hash", spec.spec_hash)
    old.set_user_attr("fmu_hashes", {"tuned": "h"})
    old.add_trial(optuna.trial.create_trial(
        params={"lambda[1]": 7.0}, value=0.5,
        distributions={"lambda[1]": optuna.distributions.FloatDistribution(2.0, 20.0, log=True)}))
    with pytest.raises(TuneError, match=r"already holds a tuning \(study.db\)"):
        open_study(tmp_path, spec, dims, 1, False, {"tuned": "h"})
    study = open_study(tmp_path, spec, dims, 1, True, {"tuned": "h"})
    assert [t.params for t in study.get_trials()] == [{"lambda[1]": 7.0}]
    assert not (tmp_path / "study.journal").exists()


def test_spec_errors_exit_2_naming_the_file_and_the_key(tmp_path):
    d = _folder(tmp_path, space='lam = [5.0, 1.0]')
    proc = subprocess.run([COSIM, "tune", "spec.toml", "--out", "o"], cwd=d,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "spec spec.toml: [tune.space] lam: lo = 5.0 must be < hi = 1.0" in proc.stderr
    (d / "u.toml").write_text(SPEC.format(controller="IT2AFSTC", space=SPACE)
                              .replace("seed = 5", "seed = 5\nsamples = 3"))
    with pytest.raises(TuneError, match=r"spec .*u.toml: \[tune\] has unknown key\(s\) "
                                        "samples"):
        load_tune_spec(d / "u.toml")
    (d / "r.toml").write_text(SPEC.format(controller="IT2AFSTC", space=SPACE)
                              .replace('dist = "uniform", low = 0.5', 'dist = "odd", low = 0.5'))
    with pytest.raises(TuneError, match=r"r.toml: random 'd_scale': unknown dist 'odd'"):
        load_tune_spec(d / "r.toml")
    # a field the controller does not have: FSTC has no fuzzy gains to adapt
    from cosim.tune.tuner import run_tune

    _folder(tmp_path, controller="FSTC", space='gamma_a = [10.0, 1000.0]')
    with pytest.raises(TuneError, match=r"\[tune.space\] gamma_a: FSTC.fmu has no parameter "
                                        r"for the field 'gamma_a' \(its tunable fields: .*alpha"):
        run_tune(d / "spec.toml", d / "o2", quiet=True)


def test_spec_paths_resolve_against_the_spec_and_a_toml_controller_builds_native(tmp_path):
    """controller and baseline TOMLs (and .fmu) are named relative to the spec's folder, a
    missing one is refused naming the key; a TOML controller is built once, native kind."""
    import zipfile

    from cosim.tune.evaluate import controller_fmu

    d = tmp_path / "my plant"
    d.mkdir()
    shutil.copy(ROOT / "examples" / "two_mass" / "tune_start.toml", d / "ctl.toml")
    shutil.copy(ROOT / "examples" / "two_mass" / "fstc.toml", d / "base line.toml")
    (d / "sys.ssp").write_bytes(b"")  # read by the tuning, not by the spec's parser
    text = (ROOT / "examples" / "two_mass" / "tune.toml").read_text()
    text = (text.replace('"build/two_mass.ssp"', '"sys.ssp"')
            .replace('controller = "tune_start.toml"', 'controller = "ctl.toml"')
            .replace('baseline = "fstc.toml"', 'baseline = "base line.toml"'))
    (d / "t.toml").write_text(text)
    spec = load_tune_spec(d / "t.toml")
    assert spec.controller == str(d / "ctl.toml")
    assert spec.goal.baseline == str(d / "base line.toml") and spec.system == d / "sys.ssp"
    (d / "m.toml").write_text(text.replace('"base line.toml"', '"gone.fmu"'))
    with pytest.raises(TuneError, match=r"\[tune.goal\] baseline = 'gone.fmu': .*gone.fmu "
                                        "not found"):
        load_tune_spec(d / "m.toml")
    fmu = controller_fmu(spec.controller, spec, tmp_path / "out")
    assert fmu.parent == tmp_path / "out" / "fmus" / "native"
    with zipfile.ZipFile(fmu) as z:
        names = z.namelist()
    assert "binaries/linux64/" + fmu.stem + ".so" in names
    assert any(n.startswith("sources/") for n in names)
    assert controller_fmu(spec.controller, spec, tmp_path / "out") == fmu  # built once


def test_the_example_spec_reads():
    spec = load_tune_spec(ROOT / "cosim" / "specs" / "tune_quick.toml")
    assert spec.paper and spec.goal.baseline == "FSTC" and spec.goal.tracking_ratio == 3.0
    assert [p.key for p in spec.space] == ["lam", "s_radius", "gamma_b", "phi"]
    assert spec.sensor["noise_std"] == [2e-4, 2e-4, 1e-3, 1e-3]
    wide = load_tune_spec(ROOT / "cosim" / "specs" / "tune_paper_noise.toml")  # README's run
    assert wide.paper and wide.stop_time == 20.0 and wide.trials == 150 and wide.draws == 6
    assert wide.sensor == spec.sensor and Path(wide.controller).name == "arm_noise_start.toml"
    assert "err_tau" in {p.key for p in wide.space}
    # the baseline's own tuning: the same draws, sensor, goal and budget (tuned against tuned)
    fstc = load_tune_spec(ROOT / "cosim" / "specs" / "tune_paper_noise_fstc.toml")
    assert Path(fstc.controller).name == "arm_noise_fstc.toml"
    for key in ("random", "derived", "fixed", "sensor", "goal", "seed", "draws", "trials",
                "validation_draws", "stop_time"):
        assert getattr(fstc, key) == getattr(wide, key), key
    # tuned against tuned: the tuned IT2-AFSTC on the tunings' validation draws, and a search
    # of its own, each against the tuned FSTC
    for name, trials in (("validate_paper_noise_tuned_vs_tuned.toml", 1),
                         ("validate_paper_noise_refined_vs_tuned.toml", 1),
                         ("tune_paper_noise_vs_tuned_fstc.toml", 150)):
        vs = load_tune_spec(ROOT / "cosim" / "specs" / name)
        assert Path(vs.goal.baseline).name == "arm_noise_fstc_tuned.toml" and vs.trials == trials
        for key in ("random", "derived", "fixed", "sensor", "seed", "draws",
                    "validation_draws", "stop_time"):
            assert getattr(vs, key) == getattr(wide, key), (name, key)
    lhs = load_tune_spec(ROOT / "cosim" / "specs" / "tune_paper_noise_lhs.toml")
    assert lhs.draw_sampling == "lhs" and wide.draw_sampling == "random"
    assert {k: v for k, v in vars(lhs).items() if k not in ("raw", "spec_hash", "source",
                                                             "draw_sampling")} == \
        {k: v for k, v in vars(wide).items() if k not in ("raw", "spec_hash", "source",
                                                          "draw_sampling")}
    # the second stage from the first's best, and the validations of its result: the same arm,
    # sensor and goal; the 40 fresh draws from a seed no tuning used
    refine = load_tune_spec(ROOT / "cosim" / "specs" / "tune_paper_noise_refine.toml")
    assert Path(refine.controller).name == "arm_noise_tuned.toml"
    assert refine.draw_sampling == "lhs" and refine.draws == 8
    for name, seed in (("tune_paper_noise_refine.toml", wide.seed),
                       ("validate_paper_noise_refined.toml", 40)):
        vs = load_tune_spec(ROOT / "cosim" / "specs" / name)
        assert vs.seed == seed, name
        for key in ("random", "derived", "fixed", "sensor", "goal", "stop_time", "step"):
            assert getattr(vs, key) == getattr(wide, key), (name, key)
    levels = [load_tune_spec(ROOT / "cosim" / "specs" / f"validate_paper_noise{n}_levels.toml")
              for n in ("", "_refined")]
    assert Path(levels[1].controller).name == "arm_noise_refined.toml"
    assert {k: v for k, v in vars(levels[0]).items() if k not in ("raw", "spec_hash", "source",
                                                                  "controller")} == \
        {k: v for k, v in vars(levels[1]).items() if k not in ("raw", "spec_hash", "source",
                                                               "controller")}
    # both starts are controllers of the arm's interface with the options on
    for path in (wide.controller, fstc.controller):
        read = read_controller_toml(tomllib.loads(Path(path).read_text()))
        assert tuple(read.interface.state) == ARM_INTERFACE.state
        assert read.config.err_tau > 0 and read.config.leakage > 0


@pytest.mark.parametrize("plant", ["my_plant", "two_mass"])
def test_the_user_plants_tune_both_controllers_alike(plant, tmp_path):
    """Each user plant's FSTC tuning has its IT2-AFSTC tuning's plant, draws, goal, seed and
    budget (tuned against tuned); the IT2-AFSTC starts from FSTC's gains. (The specs read
    in a copy of the folder, with a stand-in for the SSP that the README's steps build.)"""
    folder = tmp_path / plant
    folder.mkdir()
    for f in (ROOT / "examples" / plant).glob("*.toml"):
        shutil.copy(f, folder)
    (folder / "build").mkdir()
    (folder / "build" / {"my_plant": "pendulum.ssp", "two_mass": "two_mass.ssp"}[plant]
     ).write_bytes(b"")
    it2, fstc = (load_tune_spec(folder / f) for f in ("tune.toml", "tune_fstc.toml"))
    assert Path(fstc.controller).name == "fstc.toml" == Path(it2.goal.baseline).name
    for key in ("system", "random", "derived", "fixed", "goal", "seed", "draws", "trials",
                "validation_draws", "stop_time", "step", "ss_start", "metrics"):
        assert getattr(fstc, key) == getattr(it2, key), key
    start = read_controller_toml(tomllib.loads(Path(it2.controller).read_text())).config
    base = read_controller_toml(tomllib.loads((folder / "fstc.toml").read_text())).config
    assert start.gain0_values == (base.alpha, base.beta)
    extra = ["tuned_vs_tuned.toml"] + (["tune_refine.toml"] if plant == "two_mass" else [])
    for name in extra:  # the same plant and seed: the same 20 validation draws
        vs = load_tune_spec(folder / name)
        for key in ("system", "random", "derived", "fixed", "seed", "stop_time", "metrics"):
            assert getattr(vs, key) == getattr(it2, key), (name, key)
    assert Path(load_tune_spec(folder / "tuned_vs_tuned.toml").goal.baseline).name == \
        "fstc_tuned.toml"


def test_validation_draws_and_noise_seeds_are_apart_from_the_search(tuned, tmp_path):
    from cosim.tune.evaluate import BASELINE, TUNED, Evaluator

    spec = load_tune_spec(tuned / "spec.toml")
    f = spec.fmu_dir
    ev = Evaluator(spec, tmp_path, {TUNED: f / "IT2AFSTC.fmu", BASELINE: f / "FSTC.fmu"})
    search = {d.noise_seed for d in ev.search}
    valid = {d.noise_seed for d in ev.validation}
    assert len(search) == 2 and len(valid) == 2 and not search & valid
    q0 = {d.params["Arm.q0[1]"] for d in ev.search}
    assert not q0 & {d.params["Arm.q0[1]"] for d in ev.validation}
    assert all(d.params["Sensor.noise_dq[2]"] == 1e-3 for d in ev.search + ev.validation)
    # the tuning run validated on exactly these draws
    val = _csv(tuned / "out" / "validation.csv")
    assert {int(r["noise_seed"]) for r in val} == valid
    assert {float(r["Arm.q0[1]"]) for r in val} == {d.params["Arm.q0[1]"]
                                                     for d in ev.validation}


def test_latin_hypercube_search_draws_and_independent_validation_draws(tmp_path):
    """``[tune] draw_sampling = "lhs"``: the search's draws stratify every uncertain value
    (one draw per stratum); the validation's stay the independent ones of the default."""
    from cosim.tune.evaluate import BASELINE, TUNED, Evaluator

    d = _folder(tmp_path)
    text = (d / "spec.toml").read_text().replace("draws = 2\n", "draws = 5\n")
    (d / "lhs.toml").write_text(text.replace("seed = 5", 'seed = 5\ndraw_sampling = "lhs"'))
    (d / "iid.toml").write_text(text)
    f = d / "my fmus"
    fmus = {TUNED: f / "IT2AFSTC.fmu", BASELINE: f / "FSTC.fmu"}
    lhs = Evaluator(load_tune_spec(d / "lhs.toml"), tmp_path / "a", fmus)
    iid = Evaluator(load_tune_spec(d / "iid.toml"), tmp_path / "b", fmus)
    strata = sorted(int((x.params["Arm.q0[1]"] + 0.3) / 0.6 * 5) for x in lhs.search)
    assert strata == [0, 1, 2, 3, 4]
    assert sorted(int((x.params["Arm.d_amp[1]"] / 0.6 - 0.5) * 5) for x in lhs.search) == strata
    assert [x.params for x in lhs.validation] == [x.params for x in iid.validation]
    assert [x.params for x in lhs.search] != [x.params for x in iid.search]
    assert load_tune_spec(d / "lhs.toml").spec_hash != load_tune_spec(d / "iid.toml").spec_hash
    (d / "bad.toml").write_text(text.replace("seed = 5", 'seed = 5\ndraw_sampling = "grid"'))
    with pytest.raises(TuneError, match=r"bad.toml: \[tune\] draw_sampling = 'grid': one of "
                                        "random, lhs"):
        load_tune_spec(d / "bad.toml")


def test_the_readme_tuning_of_a_second_plant_runs_as_written(tmp_path):
    """The README's block for the two carts (plant built by pythonfmu, controller native,
    connect, tune) in a fresh clone, the spec shortened, ``--workers 1 --trials 2``."""
    from test_readme_tutorial import blocks, clone, shortened

    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Tuning: `cosim tune`")[1].split("\n## ")[0]
    block, = blocks(section, "bash")
    assert block.rstrip().endswith("--out out/two_mass_tune --workers 2")
    home = tmp_path / "my clone"
    clone(home)
    shortened(home / "examples" / "two_mass" / "tune.toml")
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}"
                                 f"{os.environ.get('PATH', '')}"}
    env.pop("PYTHONPATH", None)
    proc = subprocess.run(["bash", "-e", "-o", "pipefail", "-c",
                           block.replace("--workers 2", "--workers 1 --trials 2 --quiet")],
                          cwd=home, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    out = home / "out" / "two_mass_tune"
    rows = _csv(out / "trials.csv")
    assert [r["state"] for r in rows] == ["COMPLETE", "COMPLETE"]
    assert rows[0]["d0_status"] == "bounded"  # the preset on the carts, 0.5 s
    assert {"lambda[1]", "lambda[2]", "gamma_b[2]", "phi[1]"} <= set(rows[0])
    val = _csv(out / "validation.csv")
    assert {r["controller"].split(" ")[0] for r in val} == {"tuned", "start", "baseline"}
    report = (out / "report.md").read_text()
    assert "fstc.toml" in report and str(home) not in report  # the baseline by its file name


class _StubEvaluator:
    """run_search's view of an Evaluator without dask: each run's metrics a fixed function of
    the trial's values; records how many submitted batches are in flight; ``stop_at``: the
    collect call that raises KeyboardInterrupt (an interruption while runs are in flight)."""

    def __init__(self, spec, stop_at: int | None = None):
        from cosim.tune.evaluate import Draw

        self.spec, self.stop_at = spec, stop_at
        self.channels = {"error": ["e[1]", "e[2]"]}
        self.search = [Draw(0, {}, {}, 1), Draw(1, {}, {}, 2)]
        self.flight = self.most = self.collects = self.released = 0

    def check_values(self, values):
        pass

    def n_workers(self):
        return 1

    def run(self, jobs):
        return self.collect(self.submit(jobs))

    def submit(self, jobs):
        self.flight += 1
        self.most = max(self.most, self.flight)
        stub = self

        class P:
            def release(self):
                stub.released += 1

        p = P()
        p.jobs = list(jobs)
        return p

    def collect(self, pending):
        self.collects += 1
        if self.collects == self.stop_at:
            raise KeyboardInterrupt
        self.flight -= 1
        rows = []
        for _, d, values in pending.jobs:
            lam = values.get("lambda[1]", 5.0)
            e = 0.01 * (1 + d.index) / lam
            rows.append({"status": "bounded", **{f"{k}[{i}]": v for i in (1, 2) for k, v in
                         (("rms_e_ss", e), ("chattering_ss", lam / 10),
                          ("tv_u_per_s_ss", lam))}})
        return rows


def test_the_search_keeps_two_batches_in_flight_deterministically_and_resumes(tmp_path):
    """run_search with a stub evaluator: never more than two batches submitted and unread;
    the same seed gives the same trials from run to run; an interruption leaves
    the trials in flight RUNNING (their futures released) and --resume asks them again."""
    import optuna

    from cosim.tune.search import open_study, run_search, trial_records
    from cosim.tune.space import Dimension

    spec = load_tune_spec(_folder(tmp_path) / "spec.toml")
    dims = [Dimension("lambda[1]", "lam", 2.0, 20.0, True, 5.0)]
    params = []
    for k in range(2):
        out = tmp_path / f"s{k}"
        out.mkdir()
        study = open_study(out, spec, dims, 2, False, {"tuned": "h"})
        ev = _StubEvaluator(spec)
        timing = run_search(study, ev, dims, 7, 2, quiet=True)
        assert timing["trials_run"] == 7 and ev.most == 2 and ev.flight == 0
        params.append([r["params"]["lambda[1]"] for r in trial_records(study)])
    assert params[0] == params[1] and params[0][0] == 5.0 and len(set(params[0])) == 7
    out = tmp_path / "cut"
    out.mkdir()
    study = open_study(out, spec, dims, 2, False, {"tuned": "h"})
    ev = _StubEvaluator(spec, stop_at=3)  # the baseline's collect, then the first batch's
    with pytest.raises(KeyboardInterrupt):
        run_search(study, ev, dims, 7, 2, quiet=True)
    running = study.get_trials(states=(optuna.trial.TrialState.RUNNING,))
    assert len(running) == 4 and ev.released == 1  # the batch read when cut, the next one
    study = open_study(out, spec, dims, 2, True, {"tuned": "h"})
    run_search(study, _StubEvaluator(spec), dims, 7, 2, quiet=True)
    complete = [t for t in study.get_trials() if t.state == optuna.trial.TrialState.COMPLETE]
    assert len(complete) == 7
    again = {t.user_attrs.get("requeued_from") for t in complete} - {None}
    assert again == {t.number for t in running}


def test_best_toml_keeps_each_channel_of_a_vector_range():
    """A TOML controller's ``s_range[i]`` is one channel's radius (a tuned carts controller
    once wrote the last channel's into every one); the arm's ``s_range`` is every channel's."""
    from cosim.tune.space import config_values

    cfg = {"p": 2, "lam": [5.0, 6.0], "s_radius": [0.05, 0.05],
           "state_radius": [1.0, 1.0, 1.0, 1.0]}
    out = config_values(cfg, {"s_range[1]": 0.3, "s_range[2]": 0.2, "lambda[2]": 4.0,
                              "state_range[3]": 2.0})
    assert out["s_radius"] == [0.3, 0.2] and out["lam"] == [5.0, 4.0]
    assert out["state_radius"] == [1.0, 1.0, 2.0, 1.0]
    assert config_values(cfg, {"gain_b0[2]": 6.0})["gain_b0"] == [0.0, 6.0]  # None: 0 each
    arm = config_values(cfg, {"s_range": 0.4, "dq_range": 3.0})
    assert arm["s_radius"] == [0.4, 0.4] and arm["state_radius"] == [1.0, 1.0, 3.0, 3.0]


def test_the_tv_bound_is_its_own_when_tv_ratio_is_given(tmp_path):
    """``tv_ratio`` bounds the TV ratio on its own (a plant whose ideal torque has more TV
    than the baseline's lagging one); the chattering index keeps ``chattering_ratio``."""
    from cosim.tune.score import draw_measures

    base = {"status": "bounded", "rms_e_ss[1]": 0.3, "chattering_ss[1]": 1.0,
            "tv_u_per_s_ss[1]": 1.0}
    run = {"status": "bounded", "rms_e_ss[1]": 0.09, "chattering_ss[1]": 0.9,
           "tv_u_per_s_ss[1]": 1.03}
    goals = {}
    for name, extra in (("one", ""), ("tv", "tv_ratio = 1.05\n")):
        (tmp_path / f"{name}.toml").write_text(
            SPEC.format(controller="IT2AFSTC", space=SPACE) + extra)
        goals[name] = load_tune_spec(tmp_path / f"{name}.toml").goal
    assert goals["one"].tv_ratio == 1.0 and goals["tv"].tv_ratio == 1.05
    one, tv = (draw_measures(run, base, goals[k], 1) for k in ("one", "tv"))
    assert not one["met"] and one["c_norm"] == pytest.approx(1.03)
    assert tv["met"] and tv["c_norm"] == pytest.approx(1.03 / 1.05) and tv["chattering"] == 1.03
    rough = draw_measures({**run, "chattering_ss[1]": 1.2}, base, goals["tv"], 1)
    assert not rough["met"] and rough["c_norm"] == pytest.approx(1.2)
    (tmp_path / "abs.toml").write_text(
        SPEC.format(controller="IT2AFSTC", space=SPACE).replace(
            'baseline = "FSTC"\ntracking_ratio = 3.0\nchattering_ratio = 1.0',
            "rms_e_ss = 0.01\ntv_ratio = 1.05"))
    with pytest.raises(TuneError, match=r"\[tune.goal\] tv_ratio need a baseline"):
        load_tune_spec(tmp_path / "abs.toml")

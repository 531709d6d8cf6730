"""The presets beyond the paper (issue 13): their paper-run claims on a short horizon.

Printed plant, h = 1 ms, 4 s, steady-state window from 2 s (the 20 s figures are in the issue-13
note; the claims checked here hold on this shorter horizon already).
"""

import numpy as np
import pytest

from cosim.study.inprocess import run_closed_loop
from fmu_controller.config import PAPER_RUN_NAMES, PRESET_NAMES, config_from_dict, paper_config
from fmu_plant.arm import ArmParams
from fmu_plant.sensor import SensorParams

T, SS = 4.0, 2.0
ARM = ArmParams(coriolis="paper")


def metrics(name, noise=0.0, **changes):
    cfg = paper_config(name).replace(**changes)
    sensor = SensorParams.velocity_noise(noise, seed=1) if noise else None
    tr = run_closed_loop(cfg, ARM, h=1e-3, t_end=T, sensor=sensor)
    assert tr.ok, tr.error
    return {k: np.array(v) for k, v in tr.metrics(SS).items()}


@pytest.fixture(scope="module")
def fstc():
    return metrics("FSTC")


def test_preset_names_and_round_trip():
    assert set(PRESET_NAMES).isdisjoint(PAPER_RUN_NAMES)
    for name in PRESET_NAMES:
        cfg = paper_config(name)
        assert cfg.name == name and cfg.reaching == "fuzzy_super_twisting"
        assert config_from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="IT2-AFSTC-smooth"):
        paper_config("IT2-AFSTC-rough")


def test_smooth_tracks_5x_better_than_fstc_and_is_smoother(fstc):
    m = metrics("IT2-AFSTC-smooth")
    assert np.all(m["rms_e_ss"] <= fstc["rms_e_ss"] / 5)
    assert np.all(m["chattering_ss"] <= fstc["chattering_ss"])
    assert np.all(m["tv_u_per_s_ss"] <= fstc["tv_u_per_s_ss"])
    # the paper's IT2-AFSTC is rougher than FSTC on the same run (the starting point)
    it2 = metrics("IT2-AFSTC")
    assert np.all(it2["chattering_ss"] > fstc["chattering_ss"])


def test_smooth_noise_is_no_rougher_than_fstc_under_velocity_noise():
    f = metrics("FSTC", noise=1e-3)
    m = metrics("IT2-AFSTC-smooth-noise", noise=1e-3)
    assert np.all(m["chattering_ss"] <= f["chattering_ss"])
    assert np.all(m["tv_u_per_s_ss"] <= f["tv_u_per_s_ss"])
    assert np.all(m["rms_e_ss"] <= f["rms_e_ss"] / 2)  # 3x over 20 s; 2x by 4 s


@pytest.mark.parametrize("scale", [0.05, 10.0])
def test_robust_g_tracks_from_a_poor_initial_g_hat(fstc, scale):
    g0 = tuple(tuple(scale * g for g in row) for row in paper_config("IT2-AFSTC").g_hat0)
    m = metrics("IT2-AFSTC-robust-G", g_hat0=g0)
    # better than FSTC with the paper's G-hat (30x and 100x need the 20 s run: see the note)
    assert np.all(m["rms_e_ss"] < fstc["rms_e_ss"])
    if scale > 1:  # and better than the paper's IT2-AFSTC from the same guess
        assert np.all(m["rms_e_ss"] < metrics("IT2-AFSTC", g_hat0=g0)["rms_e_ss"])


def test_cosim_paper_reports_presets_apart_as_beyond_the_paper(tmp_path):
    from cosim.study.experiments import PaperRun, run_paper_in_process

    res = run_paper_in_process(tmp_path, t_end=1.0, ss_start=0.5, figures=False,
                               runs=(PaperRun("FSTC"), PaperRun("IT2-AFSTC-smooth")))
    text = res["report"].read_text()
    head, beyond = text.split("## Beyond the paper: this project's presets (not the paper's)")
    assert "IT2-AFSTC-smooth" not in head.split("## The paper's claims")[0].split("## Metrics")[1]
    assert "| IT2-AFSTC-smooth | 1 |" in beyond
    (claim, holds, numbers), = res["preset_claims"]
    assert claim.startswith("IT2-AFSTC-smooth (beyond the paper)") and "tracks x FSTC" in numbers
    assert set(res["metrics"]) == {"FSTC", "IT2-AFSTC-smooth"}

"""The Sensor FMU and the options beyond the paper as FMU parameters (issue 13), under fmpy in
subprocesses."""

from __future__ import annotations

import math

import pytest
from _fmu_support import run_scenario

pytestmark = pytest.mark.fmu


def test_sensor_fmu_statistics_reproducibility_delay_quantisation():
    r = run_scenario("sensor_alone")
    n = r["n"]
    for mean, std, sigma in ((r["mean"], r["std"], 0.01), (r["mean2"], r["std2"], 0.002)):
        assert abs(mean) < 4 * sigma / math.sqrt(n)
        assert abs(std - sigma) < 4 * sigma / math.sqrt(2 * n)
    assert r["same"] and r["differs"] and r["exact_q1"]
    ramp = r["ramp"]  # delay 3: the first sample held three times, then x(t_(k-3))
    assert ramp[:4] == [[0.0, -0.0, 0.0, 5.0]] * 4
    for k in range(4, 10):
        assert ramp[k] == pytest.approx([0.1 * (k - 3), -0.1 * (k - 3), 0.01 * (k - 3), 5.0])
    assert [row[0] for row in r["quant"]] == pytest.approx(
        [0.05 * round(0.012 * k / 0.05) for k in range(10)])
    # a negative noise std: initialization fails with a message naming it, steps are refused
    assert r["status_init"] == 3 and r["status_step"] == 3  # fmi2Error, as the native FMUs
    assert any("noise_std" in m and "-1.0" in m for m in r["messages"]), r["messages"]


def test_sensor_between_arm_and_preset_controller_equals_in_process():
    r = run_scenario("sensor_loop", "IT2AFSTCsmoothnoise", "IT2-AFSTC-smooth-noise", "1000",
                     "1e-3", "5", "1", "1e-4")
    assert r["rows"] == 1000 and r["finite"], r
    assert r["max_diff"] == 0.0, r


def test_options_as_parameters_of_the_paper_fmu_equal_in_process():
    r = run_scenario("sensor_loop", "IT2AFSTC", "IT2-AFSTC", "600", "1e-3", "2", "0", "0",
                     "phi[1]=0.5", "phi[2]=1.0", "velocity=lowpass", "vel_tau=0.02",
                     "g_floor=0.5")
    assert r["rows"] == 600 and r["finite"], r
    assert r["max_diff"] == 0.0, r

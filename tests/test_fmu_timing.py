"""FMU timing and environment under other hosts: a float-accumulated clock (ecos: t += h)
gives the same loop as t = k h; a controller stepped at another period than its
``sample_period`` warns once, through the logger and on stderr; an FMU in a process without
numpy says what it needs and which interpreter it found."""

from __future__ import annotations

from _fmu_support import run_scenario


def test_float_accumulated_clock_equals_the_computed_grid():
    # 11000 steps: the accumulated clock has drifted past 1e-9 h (from step ~10000 at 1 ms);
    # FSMC is the cheapest controller and shares the sample-period logic of every controller
    r = run_scenario("float_clock", "FSMC", "11000", timeout=600)
    assert r["rows"] == 11000
    assert r["clock_drift_over_h"] > 1e-9  # the old 1e-9 h snap would have missed it
    assert r["max_diff"] == 0.0


def test_sample_period_warning_once():
    r = run_scenario("sample_period", "FSTC", "0.032")  # fmpy's default 20 s / 32 ms grid
    assert r["status"] == 0
    assert len(r["warnings"]) == 1
    w = r["warnings"][0]
    assert "0.032" in w and "sample_period = 0.001" in w and "output_interval" in w
    assert w in r["stderr"]
    assert run_scenario("sample_period", "FSTC", "0.001")["warnings"] == []
    ok = run_scenario("sample_period", "IT2AFSTC", "0.002", "0.002")
    assert ok["warnings"] == [] and ok["status"] == 0


def test_bad_sample_period_is_a_discard_naming_it():
    # refused at exitInitializationMode (fmi2Error, then no step), as in the native FMUs
    r = run_scenario("sample_period", "FSMC", "0.001", "-1")
    assert r["init"] == 3 and r["status"] == 3
    assert "sample_period = -1.0" in r["stderr"]


def test_fmu_without_numpy_says_what_it_needs_and_which_python():
    for logging in ("0", "1"):
        r = run_scenario("no_numpy", "TwoLinkArm", logging)
        assert r["instantiated"] is False and r["returncode"] == 0  # a NULL, not a crash
        assert "TwoLinkArm FMU: needs numpy" in r["stderr"]
        assert "which runs Python 3." in r["stderr"] and "python" in r["stderr"]
        if logging == "1":  # pythonfmu forwards the ImportError to the FMI logger
            assert any("needs numpy" in m for m in r["log"])

"""FMU timing under other hosts' clocks and steps: a float-accumulated clock (ecos: t += h)
gives the same loop as t = k h; a controller stepped at another period than its
``sample_period`` warns once, through the logger and on stderr."""

from __future__ import annotations

from _fmu_support import run_scenario


def test_float_accumulated_clock_equals_the_computed_grid():
    r = run_scenario("float_clock", "IT2AFSTC", "20000", timeout=600)
    assert r["rows"] == 20000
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
    r = run_scenario("sample_period", "FSMC", "0.001", "-1")
    assert r["status"] == 2
    assert "sample_period = -1.0" in r["stderr"]

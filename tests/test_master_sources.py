"""Issue 21: every generated code path takes any float (``stop_if`` limits ``inf``; NaN
refused by name) and a failure caused by a bad value names the component that produced it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _fmu_support import built_fmus
from fmus.build_test_fmus import build_all

from cosim.engine.master import Master, MasterError
from cosim.engine.ssp import Connection, System
from cosim.study.paper_ssp import write_paper_ssp


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    return build_all(tmp_path_factory.getbasetemp() / "master_test_fmus")


def _chain(fmus):
    return System(name="c", components={"Src": fmus["Ramp"], "A": fmus["Feedthrough"]},
                  connections=[Connection("Src", "y", "A", "u")])


@pytest.mark.parametrize("limit", [math.inf, float("inf"), np.float64(np.inf), "inf", 1e308,
                                   np.float32(3.5)])
def test_stop_if_takes_any_float_limit(fmus, limit):
    m = Master(_chain(fmus), step=0.1)
    r = m.run(stop_time=1.0, stop_if={"A.y": limit, "Src.y": math.inf})
    assert r.status == "ok", r.error
    assert r.steps == 10 and "Src.y" in r.data.dtype.names


def test_stop_if_inf_beside_a_finite_limit_still_stops(fmus):
    r = Master(_chain(fmus), step=0.1).run(stop_time=1.0,
                                           stop_if={"A.y": math.inf, "Src.y": 0.25})
    assert r.status == "stopped" and r.failure["variable"] == "Src.y" and r.steps == 3


@pytest.mark.parametrize("limit, message", [
    (math.nan, "stop_if Src.y: limit is NaN"),
    ("nan", "stop_if Src.y: limit is NaN"),
    (-math.inf, "limit must be > 0"),
    (0.0, "limit must be > 0"),
    ("x", "limit must be a number > 0, got 'x'"),
    (True, "limit must be a number > 0"),
])
def test_stop_if_refuses_nan_and_non_positive_limits_by_name(fmus, limit, message):
    with pytest.raises(MasterError, match=message.replace("(", r"\(")):
        Master(_chain(fmus), step=0.1).run(stop_time=1.0, stop_if={"Src.y": limit})


def test_failure_from_an_overflowing_reference_names_the_reference(tmp_path):
    d = built_fmus()
    ssp = write_paper_ssp(tmp_path / "loop.ssp", d / "IT2AFSTC.fmu", d / "TwoLinkArm.fmu",
                          d / "Reference.fmu", stop_time=1.0)
    # a finite but huge reference (its rate 1e300 rad/s at t = 0: the Reference itself
    # refuses only values that overflow, 1e308 * 1e308 at initialization)
    r = Master(ssp, step=1e-3).run(stop_time=0.01, params={"Reference.amplitude[1]": 1e300,
                                                            "Reference.omega[1]": 1.0})
    assert r.status == "failed"
    assert r.failure["component"] == "Controller"  # the FMU that refused the value ...
    first = r.error.splitlines()[0]
    # ... and the component that produced it, with the connection and the value
    assert "from component Reference (Reference.dq_ref[1])" in first, r.error
    assert "Controller.dq_ref[1] = 1e+300" in first
    assert r.log["Reference"] == []  # a finite output: the Reference logged nothing

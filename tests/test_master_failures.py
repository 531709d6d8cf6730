"""Failures: FMUs that discard, return NaN or raise; systems that cannot start."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from fmus.build_test_fmus import build_all

from cosim.engine.master import Master, MasterError
from cosim.engine.ssp import Connection, SSPError, System, read_system, write_ssp


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    return build_all(tmp_path_factory.getbasetemp() / "master_test_fmus")


def faulty(fmus, mode, t_fail=0.5):
    return System(name="f", components={"D": fmus["Dahlquist"], "F": fmus["Faulty"]},
                  parameters={"F.mode": mode, "F.t_fail": t_fail})


def test_discard_stops_names_component_time_status_and_log(fmus):
    r = Master(faulty(fmus, 0), step=0.1).run(stop_time=1.0)
    assert r.status == "failed" and not r.ok
    assert r.failure["component"] == "F"
    assert r.failure["status"] == "Discard"
    assert r.failure["function"] == "fmi2DoStep"
    assert r.failure["time"] == pytest.approx(0.5)
    assert "component F" in r.error and "t=0.5" in r.error and "Discard" in r.error
    assert "rejected" in r.error  # the FMU's own log line
    # what was recorded up to the failure is kept: rows t = 0 .. 0.5
    assert r.steps == 5
    np.testing.assert_allclose(r.data["time"], np.arange(6) * 0.1, atol=1e-15)
    np.testing.assert_allclose(r.data["D.x"], 0.9 ** np.arange(6), rtol=1e-12)


def test_nan_output_stops_the_run(fmus):
    r = Master(faulty(fmus, 1, t_fail=0.3), step=0.1).run(stop_time=1.0)
    assert r.status == "failed"
    assert r.failure["component"] == "F" and r.failure["status"] == "NaN/inf"
    assert "F.y" in r.error and "t=0.3" in r.error
    assert len(r.data) == 4 and np.all(np.isfinite(r.data["F.y"]))


def test_exception_in_fmu_is_reported_as_fatal_or_error(fmus):
    r = Master(faulty(fmus, 2, t_fail=0.2), step=0.1).run(stop_time=1.0)
    assert r.status == "failed"
    assert r.failure["component"] == "F"
    assert r.failure["status"] in ("Error", "Fatal", "Discard")
    assert r.failure["time"] == pytest.approx(0.2)
    assert len(r.data) == 3


def test_c_fmu_discard_with_log(fmus):
    system = System(name="c", components={"D": fmus["CDahlquist"]},
                    parameters={"D.t_fail": 0.25})
    r = Master(system, step=0.05).run(stop_time=1.0)
    assert r.status == "failed" and r.failure["status"] == "Discard"
    assert r.failure["time"] == pytest.approx(0.25)
    assert "C FMU rejects the step from t=0.25" in r.error  # formatted by the logger proxy


def test_failed_run_then_a_good_run(fmus):
    m = Master(faulty(fmus, 0), step=0.1)
    assert m.run(stop_time=1.0).status == "failed"
    r = m.run(stop_time=1.0, params={"F.t_fail": 10.0})
    assert r.ok and len(r.data) == 11


def test_missing_fmu(fmus, tmp_path):
    system = System(name="m", components={"A": tmp_path / "nope.fmu"})
    with pytest.raises(MasterError, match="component A.*not found"):
        Master(system, step=0.1)
    p = write_ssp(tmp_path / "ok", System(name="x", components={"A": fmus["Ramp"]}))
    (p / "resources" / "A.fmu").unlink()
    with pytest.raises(SSPError, match="component 'A'.*not found"):
        read_system(p)


def test_unknown_variable_in_connection(fmus):
    system = System(name="u", components={"S": fmus["Ramp"], "A": fmus["Feedthrough"]},
                    connections=[Connection("S", "yy", "A", "u")])
    with pytest.raises(MasterError, match=r"connection S\.yy -> A\.u: component S has no "):
        Master(system, step=0.1)


def test_unknown_component_in_connection(fmus):
    system = System(name="u", components={"S": fmus["Ramp"]},
                    connections=[Connection("S", "y", "Q", "u")])
    with pytest.raises(MasterError, match="unknown component 'Q'"):
        Master(system, step=0.1)


def test_type_mismatch(fmus):
    system = System(name="t", components={"S": fmus["Ramp"], "St": fmus["Stair"]},
                    connections=[Connection("S", "y", "St", "inc")])
    with pytest.raises(MasterError, match="type mismatch.*Real.*Integer"):
        Master(system, step=0.1)


def test_causality_errors(fmus):
    a = System(name="c", components={"S": fmus["Ramp"], "A": fmus["Feedthrough"]},
               connections=[Connection("A", "u", "S", "y")])
    with pytest.raises(MasterError, match="not an output"):
        Master(a, step=0.1)
    b = System(name="c", components={"S": fmus["Ramp"], "A": fmus["Feedthrough"],
                                     "B": fmus["Ramp"]},
               connections=[Connection("S", "y", "A", "u"), Connection("B", "y", "A", "u")])
    with pytest.raises(MasterError, match="already driven"):
        Master(b, step=0.1)


def test_algebraic_loop_is_refused_in_gauss_seidel(fmus):
    system = System(name="loop", components={"A": fmus["Feedthrough"], "B": fmus["Feedthrough"]},
                    connections=[Connection("A", "y", "B", "u"), Connection("B", "y", "A", "u")])
    with pytest.raises(MasterError, match=r"algebraic loop.*A\.u.*B\.u|algebraic loop.*B\.u"):
        Master(system, step=0.1)
    # Jacobi has no algebraic loop (every link delays); an explicit override runs GS too
    assert Master(system, step=0.1, algorithm="jacobi").run(stop_time=0.5).ok
    m = Master(system, step=0.1, allow_algebraic_loops=True)
    assert m.loops and m.run(stop_time=0.5).ok


def test_feedback_through_a_state_is_not_a_loop(fmus):
    # feedthrough -> C Dahlquist (x does not depend on u) -> back: fine
    system = System(name="fb", components={"A": fmus["Feedthrough"], "D": fmus["CDahlquist"]},
                    connections=[Connection("A", "y", "D", "u"), Connection("D", "x", "A", "u")],
                    parameters={"A.gain": -1.0})
    m = Master(system, step=0.01)
    assert m.loops == [] and m.order == ("A", "D")
    r = m.run(stop_time=1.0, params={"D.k": 0.0})
    # x' = -x  (u = -x(t_k) with no delay): forward Euler exactly
    np.testing.assert_allclose(r.data["D.x"], 0.99 ** np.arange(101), rtol=1e-12)


def test_bad_order_step_and_parameters(fmus):
    system = System(name="b", components={"S": fmus["Ramp"], "D": fmus["Dahlquist"]})
    with pytest.raises(MasterError, match="unknown component 'X'"):
        Master(system, step=0.1, order=["S", "X"])
    with pytest.raises(MasterError, match="every component"):
        Master(system, step=0.1, order=["S"])
    with pytest.raises(MasterError, match="step"):
        Master(system, step=0.0)
    with pytest.raises(MasterError, match="algorithm"):
        Master(system, step=0.1, algorithm="newton")
    m = Master(system, step=0.1)
    with pytest.raises(MasterError, match="no variable 'kk'"):
        m.run(stop_time=1.0, params={"D.kk": 1.0})
    with pytest.raises(MasterError, match="unknown component"):
        m.run(stop_time=1.0, params={"Q.k": 1.0})
    with pytest.raises(MasterError, match="D.x: cannot be set"):
        m.run(stop_time=1.0, params={"D.x": 1.0})
    with pytest.raises(MasterError, match="not a valid Real"):
        m.run(stop_time=1.0, params={"D.k": "fast"})
    with pytest.raises(MasterError, match="whole number of steps"):
        m.run(stop_time=1.05)
    with pytest.raises(MasterError, match="no stop time"):
        m.run()


def test_not_an_fmu(tmp_path):
    bad = tmp_path / "bad.fmu"
    bad.write_bytes(b"not a zip")
    with pytest.raises(MasterError, match="not a valid ZIP"):
        Master(System(name="b", components={"A": bad}), step=0.1)
    wrong = tmp_path / "wrong.fmu"
    shutil.make_archive(str(wrong.with_suffix("")), "zip", tmp_path, ".")
    (tmp_path / "wrong.zip").rename(wrong)
    with pytest.raises(MasterError, match="no modelDescription.xml"):
        Master(System(name="b", components={"A": wrong}), step=0.1)


def test_fatal_fmu_is_not_reused(fmus):
    m = Master(faulty(fmus, 2, t_fail=0.2), step=0.1)
    r = m.run(stop_time=1.0)
    assert r.failure["status"] == "Fatal"  # pythonfmu turns the exception into fmi2Fatal
    assert "deliberate failure" in r.error
    with pytest.raises(MasterError, match="fmi2Fatal in an earlier run"):
        m.run(stop_time=1.0)

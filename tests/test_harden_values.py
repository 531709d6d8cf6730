"""Values bounded before a run: the master refuses them naming the field and the range."""

from __future__ import annotations

import math

import pytest
from fmus.build_test_fmus import build_all

from cosim.engine.bounds import MAX_STEPS, check_steps, check_value
from cosim.engine.master import Master, MasterError
from cosim.engine.ssp import System, read_system, write_ssp


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    return build_all(tmp_path_factory.getbasetemp() / "master_test_fmus")


def _system(fmus, **kw):
    return System(name="v", components={"D": fmus["Dahlquist"], "F": fmus["Faulty"]}, **kw)


@pytest.mark.parametrize("step, needle", [
    (1e-300, r"step = 1e-300: must be in \[1e-09, 1e\+06\] s"), (0.0, "must be in"),
    (-1e-3, "must be in"), (math.nan, "must be finite"), (math.inf, "must be finite"),
    ("fast", "not a number"), (True, "not a number")])
def test_bad_steps_are_refused(fmus, step, needle):
    with pytest.raises(MasterError, match=needle):
        Master(_system(fmus), step=step)


@pytest.mark.parametrize("stop, needle", [
    (math.nan, "stop_time = nan: must be finite"), (math.inf, "stop_time = inf"),
    (-1.0, "must be after start_time"), (1e7, "exceed the limit of 1e\\+08"),
    (0.55, "not a whole number of steps")])
def test_bad_stop_times_are_refused(fmus, stop, needle):
    m = Master(_system(fmus), step=0.1 if stop != 1e7 else 1e-3)
    with pytest.raises(MasterError, match=needle):
        m.run(stop_time=stop)


def test_non_finite_stop_time_in_an_ssd_is_refused(fmus, tmp_path):
    ssp = write_ssp(tmp_path / "s.ssp", _system(fmus, stop_time=1.0))
    system = read_system(ssp)
    for stop in (math.nan, math.inf):
        system.stop_time = stop
        with pytest.raises(MasterError, match="stop_time"):
            Master(system, step=0.1).run()


@pytest.mark.parametrize("params, needle", [
    ({"F.mode": 2**31}, r"F.mode = 2147483648: out of the 32-bit range"),
    ({"F.mode": "-2147483649"}, "out of the 32-bit range"),
    ({"F.mode": 1.5}, "not an Integer"), ({"F.mode": True}, "not an Integer"),
    ({"F.t_fail": math.nan}, "F.t_fail = nan: must be finite"),
    ({"F.t_fail": "inf"}, "must be finite"), ({"D.k": "1e400"}, "must be finite")])
def test_bad_parameter_values_are_refused(fmus, params, needle):
    m = Master(_system(fmus), step=0.1)
    with pytest.raises(MasterError, match=needle):
        m.run(stop_time=1.0, params=params)


def test_decimate_multiples_and_record_size(fmus, monkeypatch):
    import cosim.engine.bounds as bounds

    with pytest.raises(MasterError, match="decimate = 0"):
        Master(_system(fmus), step=0.1).run(stop_time=1.0, decimate=0)
    with pytest.raises(MasterError, match="step multiple of D"):
        Master(_system(fmus), step=0.1, multiples={"D": 0})
    monkeypatch.setattr(bounds, "MAX_RECORD_BYTES", 100)  # 11 rows x 2 variables: 176 bytes
    with pytest.raises(MasterError, match="record of 11 rows x 2 variables .* decimate more"):
        Master(_system(fmus), step=0.1).run(stop_time=1.0)
    Master(_system(fmus), step=0.1).run(stop_time=1.0, decimate=5)  # 3 rows: fits


def test_declared_min_max_and_large_integers():
    from types import SimpleNamespace

    v = SimpleNamespace(type="Real", min="1e-7", max="1", declaredType=None)
    assert check_value(v, "0.5", "A.s") == 0.5
    with pytest.raises(ValueError, match=r"A.s = 1e-12: out of the declared range \[1e-07, 1\]"):
        check_value(v, 1e-12, "A.s")
    i = SimpleNamespace(type="Integer", min=None, max=None, declaredType=None)
    assert check_value(i, "2147483647", "A.n") == 2**31 - 1
    with pytest.raises(ValueError, match="32-bit"):
        check_value(i, "99999999999999999999", "A.n")
    assert check_steps(0.0, 1.0, 1e-8) == MAX_STEPS

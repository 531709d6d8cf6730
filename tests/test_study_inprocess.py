"""The in-process closed loop (cosim.study.inprocess): timing, recording, failures, determinism."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from cosim.study.inprocess import CSV_COLUMNS, Trajectory, run_closed_loop
from fmu_controller.controllers import make_controller, paper_config
from fmu_plant.arm import ArmParams, ArmSimulator
from fmu_plant.reference import SinusoidReference


class PD:
    """A tiny computed-torque-free PD controller with the Controller ``step`` signature."""

    def __init__(self, kp=(60.0, 40.0), kd=(12.0, 10.0), fail_at=None, value=np.nan):
        self.kp = np.asarray(kp)
        self.kd = np.asarray(kd)
        self.fail_at = fail_at
        self.value = value
        self.calls = []

    def step(self, t, x, ref):
        self.calls.append(t)
        if self.fail_at is not None and t >= self.fail_at - 1e-12:
            return np.array([self.value, 0.0])
        e = ref[:2] - x[:2]
        de = ref[2:4] - x[2:]
        return self.kp * e + self.kd * de


def _table(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


def test_timing_and_rows_with_pd(tmp_path):
    params = ArmParams(coriolis="paper")
    ctrl = PD()
    tr = run_closed_loop(ctrl, params, h=1e-3, t_end=0.5)
    assert tr.status == "ok" and tr.error is None
    assert len(tr) == 500  # one row per control period
    assert np.array_equal(tr.time, np.arange(500) * 1e-3)  # t_k = k h, computed
    assert ctrl.calls == [k * 1e-3 for k in range(500)]
    ref = SinusoidReference()
    # row k: x(t_k), x_d(t_k), u_k; the plant from x(t_k) under u_k reaches x(t_k+1)
    sim = ArmSimulator(params, x0=(1.2, 0.4, 0.0, 0.0))
    for k in range(500):
        assert np.array_equal(np.r_[tr.q[k], tr.dq[k]], sim.x)
        r = ref.evaluate(k * 1e-3)
        assert np.array_equal(tr.q_ref[k], r[:2]) and np.array_equal(tr.ddq_ref[k], r[4:])
        assert np.array_equal(tr.u[k], ctrl.kp * (r[:2] - sim.x[:2]) + ctrl.kd * (r[2:4]
                                                                                  - sim.x[2:]))
        sim.advance(k * 1e-3, 1e-3, tr.u[k])
    np.testing.assert_array_equal(tr.e, tr.q_ref - tr.q)  # no e attribute: e = q_ref - q
    assert np.all(np.isnan(tr.s)) and np.all(np.isnan(tr.sigma_min_G))
    path = tr.to_csv(tmp_path / "pd.csv")
    header, data = _table(path)
    assert tuple(header) == CSV_COLUMNS
    assert data.shape == (500, len(CSV_COLUMNS))
    np.testing.assert_array_equal(data[:, 0], tr.time)
    np.testing.assert_array_equal(data[:, 1:3], tr.q)
    np.testing.assert_array_equal(data[:, 11:13], tr.u)  # full precision round trip


def test_controller_run_matches_manual_loop(tmp_path):
    cfg = paper_config("IT2-AFSTC")
    params = ArmParams(coriolis="paper")
    tr = run_closed_loop(cfg, params, h=1e-3, t_end=0.2)
    ctrl = make_controller(cfg)
    sim = ArmSimulator(params)
    ref = SinusoidReference()
    for k in range(200):
        t = k * 1e-3
        x = sim.x
        u = ctrl.step(t, x, ref.evaluate(t))
        assert np.array_equal(tr.u[k], u)
        assert np.array_equal(tr.s[k], ctrl.s) and np.array_equal(tr.e[k], ctrl.e)
        assert np.array_equal(tr.gain_a[k], ctrl.gains[:, 0])
        assert tr.sigma_min_G[k] == ctrl.sigma_min
        sim.advance(t, 1e-3, u)
    np.testing.assert_allclose(tr.e, tr.q_ref - tr.q, rtol=0, atol=1e-15)
    back = Trajectory.from_csv(tr.to_csv(tmp_path / "it2.csv"))
    assert np.array_equal(back.table(), tr.table()) and back.name == "it2"
    header, data = _table(tmp_path / "it2.csv")
    np.testing.assert_array_equal(data[:, 9:11], tr.s)
    np.testing.assert_array_equal(data[:, 13:], np.column_stack(
        [tr.gain_a, tr.gain_b, tr.sigma_min_G]))


def test_deterministic_bit_identical():
    a = run_closed_loop(paper_config("IT2-AFSTC"), ArmParams(coriolis="paper"), t_end=1.0)
    b = run_closed_loop(paper_config("IT2-AFSTC"), ArmParams(coriolis="paper"), t_end=1.0)
    assert a.status == b.status == "ok"
    assert np.array_equal(a.table(), b.table(), equal_nan=True)
    assert a.table().tobytes() == b.table().tobytes()


def test_non_finite_control_stops_and_keeps_rows():
    tr = run_closed_loop(PD(fail_at=0.05), ArmParams(), h=1e-3, t_end=1.0)
    assert tr.status == "failed" and not tr.ok
    assert "t=0.05" in tr.error and "u" in tr.error
    assert len(tr) == 50 and tr.time[-1] == pytest.approx(0.049)
    assert np.all(np.isfinite(tr.u)) and np.all(np.isfinite(tr.q))


def test_diverging_plant_stops():
    tr = run_closed_loop(PD(fail_at=0.01, value=1e308), ArmParams(), h=1e-3, t_end=1.0)
    assert tr.status == "failed"
    assert "plant advance" in tr.error and "diverged" in tr.error
    assert len(tr) == 11  # the row of t = 0.01 is complete (u_10 = 1e308 is finite)
    assert tr.u[-1, 0] == 1e308


class Raising(PD):
    def step(self, t, x, ref):
        if t >= 0.003 - 1e-12:
            raise ValueError("boom")
        return super().step(t, x, ref)


def test_exception_in_controller_is_recorded():
    tr = run_closed_loop(Raising(), ArmParams(), t_end=0.1)
    assert tr.status == "failed" and "boom" in tr.error and len(tr) == 3


def test_bad_arguments():
    with pytest.raises(ValueError, match=r"^h must be > 0 \(range \(0, inf\)\), got 0.0"):
        run_closed_loop(PD(), h=0.0, t_end=1.0)
    with pytest.raises(ValueError, match="t_end"):
        run_closed_loop(PD(), h=1e-3, t_end=0.0)
    with pytest.raises(ValueError, match="t_end"):
        run_closed_loop(PD(), h=1e-3, t_end=0.0105)
    with pytest.raises(ValueError, match="substep"):
        run_closed_loop(PD(), t_end=0.01, substep=-1.0)


def test_metrics_method():
    tr = run_closed_loop(PD(), ArmParams(), t_end=1.0)
    assert isinstance(tr, Trajectory)
    m = tr.metrics(ss_start=0.5)
    assert m["peak_u"] == [float(v) for v in np.abs(tr.u).max(axis=0)]

"""Master on small FMUs with analytic answers: ordering and delay, Dahlquist, stair,
a compiled C FMU, step multiples, parameters, recording and result files."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmus.build_test_fmus import build_all

from cosim.engine.master import Master, MasterError
from cosim.engine.results import read_result, sample_aligned, write_csv, write_npz, write_run
from cosim.engine.ssp import Connection, System, read_system, write_ssp


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    return build_all(tmp_path_factory.getbasetemp() / "master_test_fmus")


def chain(fmus, n=3):
    comps = {"Src": fmus["Ramp"]}
    cons = []
    prev = "Src"
    for i in range(n):
        name = "ABCDEFG"[i]
        comps[name] = fmus["Feedthrough"]
        cons.append(Connection(prev, "y", name, "u"))
        prev = name
    return System(name="chain", components=comps, connections=cons)


def test_gauss_seidel_chain_has_no_delay(fmus):
    m = Master(chain(fmus), step=0.1, algorithm="gauss-seidel")
    # derived: feedthrough links run downstream, the source (no feedthrough) after its consumer
    assert m.order.index("A") < m.order.index("B") < m.order.index("C")
    assert m.order.index("A") < m.order.index("Src")
    r = m.run(stop_time=1.0)
    assert r.ok and r.steps == 10
    d = r.data
    assert np.array_equal(d["time"], np.arange(11) * 0.1)
    # A reads the source's output at t_k; B and C get A's new output in the same period
    np.testing.assert_allclose(d["Src.y"], d["time"], rtol=0, atol=1e-15)
    assert np.array_equal(d["A.y"][1:], d["Src.y"][:-1])
    assert np.array_equal(d["B.y"], d["A.y"])
    assert np.array_equal(d["C.y"], d["A.y"])


def test_jacobi_chain_delays_one_sample_per_link(fmus):
    r = Master(chain(fmus), step=0.1, algorithm="jacobi").run(stop_time=1.0)
    d = r.data
    assert r.ok
    assert np.array_equal(d["A.y"][1:], d["Src.y"][:-1])
    assert np.array_equal(d["B.y"][2:], d["Src.y"][:-2])
    assert np.array_equal(d["C.y"][3:], d["Src.y"][:-3])
    assert np.all(d["C.y"][:3] == 0.0)


def test_declared_order_changes_the_delay(fmus):
    # source first: A sees the source's new output (no sampling offset); C before B: C lags
    m = Master(chain(fmus), step=0.1, order=["Src", "A", "C", "B"])
    d = m.run(stop_time=1.0).data
    assert np.array_equal(d["A.y"], d["Src.y"])
    assert np.array_equal(d["B.y"], d["A.y"])
    assert np.array_equal(d["C.y"][1:], d["B.y"][:-1])


def test_time_grid_is_computed_not_accumulated(fmus):
    h = 0.001
    r = Master(chain(fmus, 1), step=h).run(stop_time=1.0)
    k = np.arange(1001)
    assert np.array_equal(r.data["time"], k * h)
    assert np.array_equal(r.data["Src.t_start"][1:], k[:-1] * h)  # the FMU saw t_k = k h


@pytest.mark.parametrize("which", ["Dahlquist", "CDahlquist"])
def test_dahlquist_against_exact_solution(fmus, which):
    k, x0, h = 2.0, 1.5, 1e-3
    system = System(name="d", components={"D": fmus[which]}, parameters={"D.k": k})
    r = Master(system, step=h).run(stop_time=2.0, params={"D.x0": x0})
    assert r.ok
    t = r.data["time"]
    x = r.data["D.x"]
    n = np.arange(len(t))
    # forward Euler exactly, and the exact solution to first order in h
    np.testing.assert_allclose(x, x0 * (1 - k * h) ** n, rtol=1e-12, atol=0)
    err = np.max(np.abs(x - x0 * np.exp(-k * t)))
    assert err < k * x0 * h  # global error of Euler: O(h)
    r2 = Master(system, step=h / 2).run(stop_time=2.0, params={"D.x0": x0})
    err2 = np.max(np.abs(r2.data["D.x"] - x0 * np.exp(-k * r2.data["time"])))
    assert 1.8 < err / err2 < 2.2  # first order convergence


def test_c_fmu_driven_by_python_fmu(fmus):
    # C FMU x' = u - k x with u = t from a pythonfmu ramp; the ramp steps after its consumer
    system = System(name="mixed", components={"R": fmus["Ramp"], "D": fmus["CDahlquist"]},
                    connections=[Connection("R", "y", "D", "u")])
    m = Master(system, step=0.01)
    assert m.order == ("D", "R")
    r = m.run(stop_time=1.0, params={"D.k": 1.0, "D.x0": 0.0})
    x = [0.0]
    for i in range(100):
        x.append(x[-1] + 0.01 * (i * 0.01 - x[-1]))
    np.testing.assert_allclose(r.data["D.x"], x, rtol=1e-13, atol=1e-15)


def test_stair_integer_outputs_and_connections(fmus):
    system = System(name="stairs", components={"S1": fmus["Stair"], "S2": fmus["Stair"]},
                    connections=[Connection("S1", "counter", "S2", "inc")],
                    parameters={"S1.period": 0.1, "S2.period": 0.5})
    r = Master(system, step=0.05).run(stop_time=1.0)
    d = r.data
    assert d["S1.counter"].dtype == np.int32
    # S1 counts at t = 0, 0.1, ..., 0.9 (value after the step from t_k)
    expect1 = np.array([0] + [int(math.floor(k * 0.05 / 0.1 + 1e-9)) + 1 for k in range(20)])
    assert np.array_equal(d["S1.counter"], expect1)
    # S2 adds S1's counter (S1 steps first: feedthrough declared) at t = 0 and 0.5
    order = Master(system, step=0.05).order
    assert order == ("S1", "S2")
    k05 = 10
    assert d["S2.counter"][1] == expect1[1]
    assert d["S2.counter"][-1] == expect1[1] + expect1[k05 + 1]


def test_step_multiples(fmus):
    system = System(name="m", components={"D": fmus["Dahlquist"], "R": fmus["Ramp"]})
    m = Master(system, step=0.01, multiples={"D": 4})
    r = m.run(stop_time=1.0, params={"D.k": 1.0})
    x = r.data["D.x"]
    k = np.arange(101)
    steps = (k + 3) // 4  # the step from t_4j lands at row 4j+1 and holds
    np.testing.assert_allclose(x, (1 - 0.04) ** steps, rtol=1e-12)
    np.testing.assert_allclose(r.data["R.y"], k * 0.01, rtol=0, atol=1e-15)
    with pytest.raises(MasterError, match="multiple"):
        m.run(stop_time=1.01)


def test_decimation_and_selected_variables(fmus):
    m = Master(chain(fmus), step=0.01)
    full = m.run(stop_time=1.0)
    dec = m.run(stop_time=1.0, record=["C.y", "Src.y"], decimate=10)
    assert dec.data.dtype.names == ("time", "C.y", "Src.y")
    assert len(dec.data) == 11
    assert np.array_equal(dec.data["C.y"], full.data["C.y"][::10])
    np.testing.assert_allclose(dec.data["time"], np.arange(11) * 0.1, rtol=0, atol=1e-15)
    with pytest.raises(MasterError, match="no variable"):
        m.run(stop_time=1.0, record=["C.nope"])


def test_master_is_reusable_and_parameters_apply(fmus):
    system = System(name="g", components={"Src": fmus["Ramp"], "A": fmus["Feedthrough"]},
                    connections=[Connection("Src", "y", "A", "u")], parameters={"A.gain": 2.0})
    m = Master(system, step=0.1)
    r1 = m.run(stop_time=1.0)
    r2 = m.run(stop_time=1.0, params={"A.gain": "3.5"})
    r3 = m.run(stop_time=1.0)
    np.testing.assert_allclose(r1.data["A.y"][1:], 2.0 * r1.data["Src.y"][:-1])
    np.testing.assert_allclose(r2.data["A.y"][1:], 3.5 * r2.data["Src.y"][:-1])
    assert np.array_equal(r1.data, r3.data)


def test_linear_transformation_on_connection(fmus, tmp_path):
    system = System(name="lt", components={"Src": fmus["Ramp"], "A": fmus["Feedthrough"]},
                    connections=[Connection("Src", "y", "A", "u", factor=-2.0, offset=1.0)])
    p = write_ssp(tmp_path / "lt.ssp", system)
    back = read_system(p)
    assert back.connections[0].factor == -2.0 and back.connections[0].offset == 1.0
    d = Master(back, step=0.1).run(stop_time=0.5).data
    np.testing.assert_allclose(d["A.y"][1:], -2.0 * d["Src.y"][:-1] + 1.0)


def test_result_files_roundtrip(fmus, tmp_path):
    import fmpy.util

    system = System(name="s", components={"S": fmus["Stair"], "D": fmus["Dahlquist"]})
    r = Master(system, step=0.1).run(stop_time=1.0)
    paths = write_run(r, tmp_path / "out")
    a = fmpy.util.read_csv(paths["csv"])
    assert a.dtype.names == r.data.dtype.names
    for n in r.data.dtype.names:
        assert np.array_equal(a[n], r.data[n].astype(float))
    b = read_result(paths["npz"])
    assert b.dtype == r.data.dtype and np.array_equal(b, r.data)
    header = paths["csv"].read_text().splitlines()[0]
    assert header == '"time","S.counter","D.x"'
    write_csv(tmp_path / "sub.csv", r.data, ["D.x"])
    assert read_result(tmp_path / "sub.csv").dtype.names == ("time", "D.x")
    write_npz(tmp_path / "x.npz", r.data, {"a": 1})


def test_sample_aligned_shifts_controller_rows():
    d = np.zeros(4, dtype=[("time", float), ("Controller.u", float), ("Arm.q", float)])
    d["time"] = [0, 1, 2, 3]
    d["Controller.u"] = [0, 10, 20, 30]
    d["Arm.q"] = [5, 6, 7, 8]
    s = sample_aligned(d)
    assert list(s["time"]) == [0, 1, 2]
    assert list(s["Controller.u"]) == [10, 20, 30]
    assert list(s["Arm.q"]) == [5, 6, 7]


def test_generated_loop_has_no_per_step_lookups(fmus):
    from cosim.engine.loopgen import compile_loop
    from cosim.engine.plan import Plan

    m = Master(chain(fmus), step=0.1)
    plan = Plan(m, m._record_list(None))
    for u in plan.units:
        u.instantiate(False)
    try:
        plan.bind()
        rec = np.zeros((2, plan.nbus["Real"]))
        compile_loop(plan, 0.0, 0.1, 1, rec, rec[:, :0].astype(np.int32),
                     rec[:, :0].astype(np.int32))
        body = plan.source.split("for k in range")[1]
        assert "[" not in body.replace("rec_r[row]", "").replace("rec_i[row]", "").replace(
            "rec_b[row]", "")
    finally:
        for u in plan.units:
            u.free(False)


def test_stop_if_stops_after_the_first_step_past_the_limit(fmus):
    m = Master(chain(fmus, 1), step=0.01)
    r = m.run(stop_time=1.0, stop_if={"Src.y": 0.305}, record=["A.y"])
    assert r.status == "stopped" and not r.ok
    assert r.steps == 31  # y = t after the step: 0.31 is the first value above 0.305
    assert r.data["Src.y"][-1] == pytest.approx(0.31) and len(r.data) == 32
    assert r.failure["variable"] == "Src.y" and "0.305" in r.error
    assert m.run(stop_time=1.0, stop_if={"Src.y": 5.0}).status == "ok"
    with pytest.raises(MasterError, match="stop_if A.u: expected a Real output"):
        m.run(stop_time=1.0, stop_if={"A.u": 1.0})
    with pytest.raises(MasterError, match="limit must be > 0"):
        m.run(stop_time=1.0, stop_if={"Src.y": 0.0})

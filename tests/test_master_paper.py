"""The paper loop (real FMUs from build_fmus.py) under this master: Gauss-Seidel equals the
in-process loop; libcosim (Jacobi) on the same SSP equals this master's Jacobi mode; the
delay a Jacobi host adds, measured."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bench.master_cases import paper_ssp, reference_loop, run_libcosim
from cosim.engine.master import Master
from cosim.engine.results import sample_aligned

T_END = 2.0
H = 1e-3
X = ["Arm.q[1]", "Arm.q[2]", "Arm.dq[1]", "Arm.dq[2]"]
U = ["Controller.u[1]", "Controller.u[2]"]


@pytest.fixture(scope="module")
def ssp(tmp_path_factory):
    from _fmu_support import built_fmus

    return paper_ssp(tmp_path_factory.mktemp("paper"), "IT2-AFSTC", built_fmus())


@pytest.fixture(scope="module")
def gs(ssp):
    r = Master(ssp, step=H, algorithm="gauss-seidel").run(stop_time=T_END)
    assert r.ok, r.error
    return r


@pytest.fixture(scope="module")
def jacobi(ssp):
    r = Master(ssp, step=H, algorithm="jacobi").run(stop_time=T_END)
    assert r.ok, r.error
    return r


def test_paper_order_is_controller_arm_reference(ssp):
    assert Master(ssp, step=H).order == ("Controller", "Arm", "Reference")


def test_gauss_seidel_equals_the_in_process_loop(gs):
    ref = reference_loop("IT2-AFSTC", H, T_END, coriolis="paper")
    a = sample_aligned(gs.data)  # row k: x(t_k), x_d(t_k), u_k
    n = len(a)
    assert n == round(T_END / H) and len(ref["x"]) >= n, (n, len(ref["x"]))
    x = np.column_stack([a[v] for v in X])
    u = np.column_stack([a[v] for v in U])
    # README: the FMUs equal the in-process loop bit for bit
    np.testing.assert_array_equal(x, ref["x"][:n])
    np.testing.assert_array_equal(u, ref["u"][:n])
    qd = np.column_stack([a["Reference.q_ref[1]"], a["Reference.q_ref[2]"]])
    np.testing.assert_array_equal(qd, ref["ref"][:n, :2])


def _inprocess_columns(traj):
    """x (N,4) and u (N,2) from cosim.study.inprocess's Trajectory."""
    for xs, us in (("x", "u"), ("state", "u")):
        if hasattr(traj, xs) and hasattr(traj, us):
            return np.asarray(getattr(traj, xs)), np.asarray(getattr(traj, us))
    if hasattr(traj, "q") and hasattr(traj, "dq"):
        return np.column_stack([np.asarray(traj.q), np.asarray(traj.dq)]), np.asarray(traj.u)
    raise AssertionError(f"unknown Trajectory layout: {sorted(vars(traj))}")


def test_gauss_seidel_equals_cosim_inprocess(gs):
    from cosim.study.inprocess import run_closed_loop
    from fmu_controller.controllers import paper_config
    from fmu_plant.arm import ArmParams

    traj = run_closed_loop(paper_config("IT2-AFSTC"), arm_params=ArmParams(coriolis="paper"),
                           h=H, t_end=T_END)
    x, u = _inprocess_columns(traj)
    a = sample_aligned(gs.data)
    assert len(a) == len(x) == len(u) == round(T_END / H), (len(a), len(x), len(u))
    np.testing.assert_array_equal(np.column_stack([a[v] for v in X]), x)
    np.testing.assert_array_equal(np.column_stack([a[v] for v in U]), u)


def test_libcosim_equals_master_jacobi(ssp, jacobi):
    names = X + U + ["Reference.q_ref[1]"]
    lc = run_libcosim(ssp, H, T_END, names)
    for v in names:  # README: with the time-grid snap, exactly equal (0.0 over 2 s)
        assert len(lc[v]) == len(jacobi.data) - 1, (v, len(lc[v]), len(jacobi.data))
        np.testing.assert_array_equal(lc[v], jacobi.data[v][1:], err_msg=v)


def test_jacobi_delay_is_measured(gs, jacobi, tmp_path_factory):
    def metrics(data):
        e = np.column_stack([data["Reference.q_ref[1]"] - data["Arm.q[1]"],
                             data["Reference.q_ref[2]"] - data["Arm.q[2]"]])
        u = np.column_stack([data[v] for v in U])
        return {"rms_e": np.sqrt(np.mean(e**2, axis=0)).tolist(),
                "tv_u": np.sum(np.abs(np.diff(u, axis=0)), axis=0).tolist()}

    a_gs = sample_aligned(gs.data)
    a_j = sample_aligned(jacobi.data)
    m_gs, m_j = metrics(a_gs), metrics(a_j)
    # the controller is the same; in Jacobi the arm applies u_(k-1): the loops differ. Pinned
    # to the measured magnitudes (+-10 %) over the first 2 s: arm angles by up to 0.0448 rad
    # (q[2]), velocities by up to 0.496 rad/s (dq[2])
    diff = {v: float(np.max(np.abs(a_gs[v] - a_j[v]))) for v in X}
    assert 0.040 < max(diff["Arm.q[1]"], diff["Arm.q[2]"]) < 0.050, diff
    assert 0.45 < max(diff["Arm.dq[1]"], diff["Arm.dq[2]"]) < 0.55, diff
    # ... and in Jacobi the arm's input lags the controller's output by one period
    report = {"gauss_seidel": m_gs, "jacobi": m_j,
              "max_abs_dq": float(np.max(np.abs(a_gs["Arm.q[1]"] - a_j["Arm.q[1]"])))}
    out = tmp_path_factory.getbasetemp() / "jacobi_vs_gs.json"
    out.write_text(json.dumps(report, indent=2))
    for m in (m_gs, m_j):
        assert all(np.isfinite(m["rms_e"])) and all(np.isfinite(m["tv_u"]))

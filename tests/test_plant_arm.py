"""Tests of the two-link arm model (eqs 30-32) and its RK4 simulator."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import sympy as sp

from fmu_plant.arm import ArmParams, ArmSimulator, arm_energy, arm_mass_matrix, arm_rhs

STATES = [
    (1.2, 0.4, 0.0, 0.0),
    (0.3, -1.1, 0.7, -2.0),
    (-2.5, 2.9, -1.3, 0.4),
    (0.0, 0.0, 3.0, 3.0),
]
INPUTS = [(0.0, 0.0), (1.5, -2.0), (-7.0, 0.3)]
TIMES = [0.0, 0.37, 4.2, 17.9]


def _printed_rhs(t, x, u, p: ArmParams):
    """Eq. 30 written from the printed matrices of section 5.1, with numpy."""
    q1, q2, w1, w2 = x
    m1 = p.m1 + p.dm1 * np.sin(p.mass_freq * t)
    m2 = p.m2 + p.dm2 * np.sin(p.mass_freq * t)
    l1, l2, g = p.l1, p.l2, p.g
    mprime = m2 * l1 * l2 * (np.sin(q1) * np.sin(q2) + (np.cos(q1) * np.cos(q2)))
    M = np.array([[(m1 + m2) * l1**2, mprime], [mprime, m2 * l2**2]])
    cprime = m2 * l1 * l2 * (np.cos(q1) * np.sin(q2) - np.sin(q1) * np.cos(q2))
    C = cprime * np.array([[0.0, -w2], [-w1, 0.0]])
    Gr = np.array([-(m1 + m2) * l1 * g * np.sin(q1), -m2 * l2 * g * np.sin(q2)])
    d = np.array(
        [
            0.6 * np.sin(2 * t) + 0.4 * np.sin(w1) + 0.2 * q1,
            0.5 * np.sin(2 * t) + 0.4 * np.sin(w2) + 0.2 * q2,
        ]
    )
    qdd = np.linalg.solve(M, np.asarray(u) + d - C @ np.array([w1, w2]) - Gr)
    return np.array([w1, w2, qdd[0], qdd[1]])


@pytest.mark.parametrize("x", STATES)
@pytest.mark.parametrize("u", INPUTS)
@pytest.mark.parametrize("t", TIMES)
def test_paper_form_matches_printed_equations(t, x, u):
    p = ArmParams(coriolis="paper")
    np.testing.assert_allclose(arm_rhs(t, x, u, p), _printed_rhs(t, x, u, p), rtol=1e-12,
                               atol=1e-12)


@pytest.fixture(scope="module")
def sympy_lagrange_rhs():
    """Independent derivation: Lagrange equations of two point masses on massless links,
    absolute angles from the upward vertical; generalized forces tau = u + d."""
    t = sp.symbols("t")
    m1, m2, l1, l2, g = sp.symbols("m1 m2 l1 l2 g", positive=True)
    q1 = sp.Function("q1")(t)
    q2 = sp.Function("q2")(t)
    x1, y1 = l1 * sp.sin(q1), l1 * sp.cos(q1)
    x2, y2 = x1 + l2 * sp.sin(q2), y1 + l2 * sp.cos(q2)
    T = sp.Rational(1, 2) * m1 * (x1.diff(t) ** 2 + y1.diff(t) ** 2) + sp.Rational(1, 2) * m2 * (
        x2.diff(t) ** 2 + y2.diff(t) ** 2
    )
    V = m1 * g * y1 + m2 * g * y2
    L = T - V
    tau1, tau2 = sp.symbols("tau1 tau2")
    eqs = [
        sp.diff(L.diff(qi.diff(t)), t) - L.diff(qi) - taui
        for qi, taui in ((q1, tau1), (q2, tau2))
    ]
    a1, a2, w1, w2, s1, s2 = sp.symbols("a1 a2 w1 w2 s1 s2")
    subs = {
        q1.diff(t, 2): a1, q2.diff(t, 2): a2,
    }
    eqs = [e.subs(subs) for e in eqs]
    eqs = [e.subs({q1.diff(t): w1, q2.diff(t): w2}) for e in eqs]
    eqs = [e.subs({q1: s1, q2: s2}) for e in eqs]
    # eq_i = sum_j M_ij a_j + b_i - tau_i, linear in the accelerations: read M and b off it
    Ms = sp.Matrix(2, 2, lambda i, j: sp.expand(eqs[i]).coeff((a1, a2)[j]))
    bs = sp.Matrix([eqs[i].subs({a1: 0, a2: 0}) for i in range(2)])
    args = (s1, s2, w1, w2, tau1, tau2, m1, m2, l1, l2, g)
    fM = sp.lambdify(args, Ms.tolist(), modules="math")
    fb = sp.lambdify(args, bs.tolist(), modules="math")

    def f(*vals):
        return np.linalg.solve(np.array(fM(*vals), dtype=float),
                               -np.array(fb(*vals), dtype=float).ravel())

    return f


@pytest.mark.parametrize("x", STATES)
@pytest.mark.parametrize("u", INPUTS)
@pytest.mark.parametrize("t", TIMES)
def test_lagrange_form_matches_sympy_derivation(sympy_lagrange_rhs, t, x, u):
    p = ArmParams()  # coriolis="lagrange", mass variation and disturbance on
    m1, m2 = p.masses(t)
    d1 = p.d_amp[0] * math.sin(p.d_freq * t) + p.d_vel[0] * math.sin(x[2]) + p.d_pos[0] * x[0]
    d2 = p.d_amp[1] * math.sin(p.d_freq * t) + p.d_vel[1] * math.sin(x[3]) + p.d_pos[1] * x[1]
    a1, a2 = sympy_lagrange_rhs(*x, u[0] + d1, u[1] + d2, m1, m2, p.l1, p.l2, p.g)
    np.testing.assert_allclose(arm_rhs(t, x, u, p), [x[2], x[3], a1, a2], rtol=1e-11,
                               atol=1e-11)


def test_mass_variation_and_disturbance_switches():
    x, u = (0.3, -1.1, 0.7, -2.0), (1.0, 2.0)
    p_off = ArmParams(mass_variation=False, disturbance=False)
    p_on = ArmParams()
    # at t = 0 the mass variation vanishes; the disturbance does not (0.4 sin q' + 0.2 q)
    assert not np.allclose(arm_rhs(0.0, x, u, p_off), arm_rhs(0.0, x, u, p_on))
    p_mass_only = ArmParams(disturbance=False)
    np.testing.assert_allclose(arm_rhs(0.0, x, u, p_off), arm_rhs(0.0, x, u, p_mass_only))
    assert p_on.masses(math.pi / 2) == pytest.approx((2.5, 1.4))
    assert p_off.masses(math.pi / 2) == (2.0, 1.0)


def test_mass_matrix_and_energy_consistent():
    p = ArmParams(mass_variation=False, disturbance=False)
    x = np.array([0.3, -1.1, 0.7, -2.0])
    M = arm_mass_matrix(0.0, x[:2], p)
    pot = (p.m1 + p.m2) * p.g * p.l1 * math.cos(x[0]) + p.m2 * p.g * p.l2 * math.cos(x[1])
    assert arm_energy(0.0, x, p) == pytest.approx(0.5 * x[2:] @ M @ x[2:] + pot, rel=1e-14)


def _run(p, x0, t_end, substep, h=1e-3, u=(0.0, 0.0)):
    sim = ArmSimulator(p, x0=x0, substep=substep, integrator="rk4")
    n = round(t_end / h)
    for k in range(n):
        sim.advance(k * h, h, u)
    return sim


def test_lagrange_form_conserves_energy():
    p = ArmParams(mass_variation=False, disturbance=False, coriolis="lagrange")
    x0 = (1.2, 0.4, 0.0, 0.0)
    e0 = arm_energy(0.0, x0, p)
    sim = ArmSimulator(p, x0=x0, substep=1e-4, integrator="rk4")
    drift = 0.0
    for k in range(50):  # 5 s in 0.1 s intervals
        x = sim.advance(k * 0.1, 0.1, (0.0, 0.0))
        drift = max(drift, abs(arm_energy(sim.t, x, p) - e0))
    assert sim.t == pytest.approx(5.0)
    assert drift < 1e-6
    # it did move a lot (a swinging double pendulum, not a trivial rest state)
    assert np.max(np.abs(sim.x[2:])) > 1.0


def test_paper_form_does_not_conserve_energy():
    """The printed Coriolis matrix is not the Lagrangian one (DESIGN.md section 2)."""
    p = ArmParams(mass_variation=False, disturbance=False, coriolis="paper")
    x0 = (1.2, 0.4, 0.0, 0.0)
    e0 = arm_energy(0.0, x0, p)
    sim = ArmSimulator(p, x0=x0, substep=1e-4, integrator="rk4")
    for k in range(50):
        sim.advance(k * 0.1, 0.1, (0.0, 0.0))
    assert abs(arm_energy(sim.t, sim.x, p) - e0) > 1.0


def test_rk4_fourth_order():
    p = ArmParams()  # forced, time-varying: the non-autonomous RK4 must keep its order
    x0 = (1.2, 0.4, 0.0, 0.0)
    u = (1.0, -0.5)
    # 0.5 s of a violent swing; sub-steps in the asymptotic range (the ratios measured here are
    # 13.6 and 16.0: the error is C h^4 + O(h^5))
    ref = _run(p, x0, 0.5, 1e-3 / 16, h=0.05, u=u).x
    err = []
    for sub in (4e-3, 2e-3, 1e-3):
        err.append(np.max(np.abs(_run(p, x0, 0.5, sub, h=0.05, u=u).x - ref)))
    r1, r2 = err[0] / err[1], err[1] / err[2]
    assert 12.0 < r1 < 20.0, err
    assert 12.0 < r2 < 20.0, err


def test_substep_count_and_time():
    sim = ArmSimulator(ArmParams(), substep=1e-4)
    assert sim.n_substeps(1e-3) == 10
    assert sim.n_substeps(1.05e-4) == 2
    assert sim.n_substeps(1e-5) == 1
    # one advance of 1 ms == ten advances of 0.1 ms
    a = ArmSimulator(ArmParams(), substep=1e-4)
    b = ArmSimulator(ArmParams(), substep=1e-4)
    a.advance(0.0, 1e-3, (1.0, 2.0))
    for i in range(10):
        b.advance(i * 1e-4, 1e-4, (1.0, 2.0))
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-14)
    assert a.t == pytest.approx(1e-3)


def test_state_roundtrip_and_reset():
    sim = ArmSimulator(ArmParams(coriolis="paper"))
    sim.advance(0.0, 1e-3, (1.0, 2.0))
    st = sim.get_state()
    x1 = sim.advance(sim.t, 1e-3, (0.5, 0.5))
    sim.set_state(st)
    x2 = sim.advance(sim.t, 1e-3, (0.5, 0.5))
    assert np.array_equal(x1, x2)
    st["x"][0] = 99.0  # the snapshot is a copy
    assert sim.x[0] != 99.0
    sim.reset()
    assert sim.t == 0.0 and np.array_equal(sim.x, [1.2, 0.4, 0.0, 0.0])
    out = sim.x
    out[0] = 5.0  # x returns a copy
    assert sim.x[0] == 1.2


def test_params_replace_and_dict():
    p = ArmParams()
    q = dataclasses.replace(p, m1=3.0, coriolis="paper")
    assert q.m1 == 3.0 and q.coriolis == "paper"
    assert not np.allclose(arm_rhs(0.1, STATES[1], (0, 0), p), arm_rhs(0.1, STATES[1], (0, 0), q))
    assert ArmParams.from_dict(q.to_dict()) == q


@pytest.mark.parametrize(
    "kwargs, word",
    [
        ({"coriolis": "lagrangian"}, "coriolis"),
        ({"m1": 0.0}, "m1"),
        ({"l2": -1.0}, "l2"),
        ({"g": float("nan")}, r"^g must be a finite real number, got nan"),
        ({"dm1": 2.0}, "dm1"),
        ({"d_amp": (1.0, 2.0, 3.0)}, "d_amp"),
        ({"d_vel": (1.0, float("inf"))}, "d_vel"),
    ],
)
def test_bad_params(kwargs, word):
    with pytest.raises(ValueError, match=word):
        ArmParams(**kwargs)


def test_bad_inputs():
    p = ArmParams()
    with pytest.raises(ValueError, match=r"^x must have shape \(4,\), got shape \(3,\)"):
        arm_rhs(0.0, [1.0, 2.0, 3.0], [0, 0], p)
    with pytest.raises(ValueError, match=r"^u must be finite, got \[0.0, nan\]"):
        arm_rhs(0.0, [1.0, 2.0, 3.0, 4.0], [0, float("nan")], p)
    with pytest.raises(ValueError, match=r"^t must be a finite real number, got inf"):
        arm_rhs(float("inf"), [1.0, 2.0, 3.0, 4.0], [0, 0], p)
    with pytest.raises(ValueError, match="params"):
        arm_rhs(0.0, [1.0, 2.0, 3.0, 4.0], [0, 0], {"m1": 2})
    with pytest.raises(ValueError, match="substep"):
        ArmSimulator(p, substep=0.0)
    with pytest.raises(ValueError, match="x0"):
        ArmSimulator(p, x0=[1.0, 2.0])
    sim = ArmSimulator(p)
    with pytest.raises(ValueError, match=r"^h must be > 0 \(range \(0, inf\)\), got -0.001"):
        sim.advance(0.0, -1e-3, (0.0, 0.0))
    with pytest.raises(ValueError, match=r"^u must be finite, got \[0.0, inf\]"):
        sim.advance(0.0, 1e-3, (0.0, float("inf")))
    with pytest.raises(ValueError, match=r"^u must have shape \(2,\), got length 1"):
        sim.advance(0.0, 1e-3, (0.0,))
    with pytest.raises(ValueError, match=r"^u must be an array of 2 finite reals, got 3.0"):
        sim.advance(0.0, 1e-3, 3.0)
    assert sim.t == 0.0 and np.array_equal(sim.x, [1.2, 0.4, 0.0, 0.0])  # unchanged
    with pytest.raises(ValueError, match="diverged"):
        sim.advance(0.0, 1e-3, (1e308, 0.0))
    assert sim.t == 0.0 and np.array_equal(sim.x, [1.2, 0.4, 0.0, 0.0])  # unchanged
    with pytest.raises(ValueError, match="state"):
        sim.set_state({"t": 0.0, "x": [1.0, float("nan"), 0.0, 0.0]})


def test_integrators_replay_each_period_close_to_rk4_at_1e5():
    """Per control period, from each recorded state x(t_k) under the recorded u_k: DP5 at one
    step per period (the default) is at least as accurate as RK4 at DESIGN.md's 1e-4 s (both at
    the rounding floor), and RK4 at 1e-3 s stays within the master benchmark's 1e-9 rad. (Over
    a whole run an open-loop replay cannot stay that close for any integrator: the upright arm
    is unstable.)"""
    from cosim.study.inprocess import run_closed_loop

    params = ArmParams(coriolis="paper")
    tr = run_closed_loop("IT2-AFSTC", params, t_end=1.0)
    x = np.column_stack([tr.q, tr.dq])
    cases = {("rk4", 1e-4): 0.0, ("rk4", 1e-3): 0.0, ("dp5", 1e-3): 0.0}
    for k in range(0, len(tr), 7):
        t = k * tr.h
        fine = ArmSimulator(params, x0=tuple(x[k]), substep=1e-5, t0=t,
                            integrator="rk4").advance(t, tr.h, tr.u[k])
        for integrator, sub in cases:
            got = ArmSimulator(params, x0=tuple(x[k]), substep=sub, t0=t,
                               integrator=integrator).advance(t, tr.h, tr.u[k])
            err = float(np.abs(got - fine).max())
            cases[integrator, sub] = max(cases[integrator, sub], err)
    assert cases["dp5", 1e-3] <= max(cases["rk4", 1e-4], 8e-15), cases
    assert cases["rk4", 1e-3] < 1e-9, cases
    assert ArmSimulator(params).integrator == "dp5" and ArmSimulator(params).substep == 1e-3

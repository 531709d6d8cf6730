"""Options beyond the paper (issue 13): each law against hand-computed steps, and the paper's
five runs bit-identical with every option off."""

import math

import numpy as np
import pytest

from cosim.study.inprocess import run_closed_loop
from fmu_controller.controllers import config_from_dict, make_controller, paper_config
from fmu_controller.differentiator import (
    LEVANT_LAMBDA0,
    LEVANT_LAMBDA1,
    levant_step,
    lowpass_step,
)
from fmu_controller.projection import project_g_hat
from fmu_controller.reaching import z_integrand
from fmu_plant.arm import ArmParams

X0 = np.array([1.2, 0.4, 0.0, 0.0])


def ref_at(t):
    return np.array([math.sin(t), math.cos(t), math.cos(t), -math.sin(t), -math.sin(t),
                     -math.cos(t)])


PAPER_RUNS_2S = ("FSMC", "FSMC-high", "FSTC", "FSTC-high", "IT2-AFSTC")
#: The options' own functions, as the controllers module calls them.
OPTION_FUNCTIONS = ("project_g_hat", "z_integrand", "levant_step", "lowpass_step")
#: Every option's field and its "off" value.
OPTIONS_OFF = {"leakage": 0.0, "theta_bound": None, "u_max": None, "dead_zone": 0.0,
               "phi": None, "g_floor": 0.0, "velocity": "measured"}


def _never(name):
    def fail(*args, **kwargs):
        raise AssertionError(f"{name} was called with every option off")
    return fail


# "Bit-identical" is checked between runs in this process: the paper's run (defaults) against
# the same run with every option's function replaced by one that fails (so no option code is
# reached), with the options set to their "off" values explicitly and with the option keys
# removed from the configuration. Across machines the paper's runs are held by the golden
# metrics (tests/test_golden.py, 1e-9 relative), never by a digest of floating-point results.
@pytest.mark.parametrize("name", PAPER_RUNS_2S)
def test_paper_runs_bit_identical_with_options_off(name, monkeypatch):
    import fmu_controller.controllers as controllers

    plant = ArmParams(coriolis="paper")
    ref = run_closed_loop(paper_config(name), plant, h=1e-3, t_end=2.0).table()
    assert np.all(np.isfinite(ref)) and len(ref) == 2000
    for fn in OPTION_FUNCTIONS:
        assert callable(getattr(controllers, fn))
        monkeypatch.setattr(controllers, fn, _never(fn))
    explicit = paper_config(name).replace(
        **{k: v for k, v in OPTIONS_OFF.items() if k != "phi"}, phi=(0.0, 0.0))
    removed = {k: v for k, v in paper_config(name).to_dict().items() if k not in OPTIONS_OFF}
    assert len(removed) < len(paper_config(name).to_dict())
    for cfg in (paper_config(name), explicit, config_from_dict(removed)):
        tr = run_closed_loop(cfg, plant, h=1e-3, t_end=2.0)
        assert tr.status == "ok", tr.error
        np.testing.assert_array_equal(tr.table(), ref)


def test_an_option_on_reaches_its_function(monkeypatch):
    """The replacement above can fail: with the G-hat projection on, its function runs."""
    import fmu_controller.controllers as controllers

    monkeypatch.setattr(controllers, "project_g_hat", _never("project_g_hat"))
    cfg = paper_config("IT2-AFSTC").replace(g_floor=0.1)
    tr = run_closed_loop(cfg, ArmParams(coriolis="paper"), h=1e-3, t_end=0.01)
    assert tr.status != "ok" and "project_g_hat was called" in str(tr.error), tr.error


# --- phi: the boundary layer of z ------------------------------------------------------------

def test_z_integrand_hand_values():
    assert z_integrand([0.3, -0.3, 0.0], [0.0, 0.0, 0.0]) == [1.0, -1.0, 0.0]
    assert z_integrand([0.3, -0.3, 0.0, 2.0, -2.0], [1.2, 1.2, 1.2, 1.0, 1.0]) == [
        0.25, -0.25, 0.0, 1.0, -1.0]


def test_phi_makes_z_integrate_sat():
    h = 1e-3
    cfg = paper_config("IT2-AFSTC").replace(phi=(2.0, 0.5))
    ctrl = make_controller(cfg)
    ctrl.step(0.0, X0, ref_at(0.0))
    s0 = ctrl.s.copy()
    # e = [-1.2, 0.6], e' = [1, 0]: s = [1 - 6, 0 + 3.6] = [-5, 3.6]: outside both layers? no:
    # s1 / 2 = -2.5 -> -1 (saturated), s2 / 0.5 = 7.2 -> +1; take a state inside the layers too
    np.testing.assert_allclose(s0, [1.0 + 5.0 * -1.2, 0.0 + 6.0 * 0.6], rtol=1e-14)
    ctrl.step(h, X0, ref_at(h))
    np.testing.assert_allclose(ctrl.z, [-h, h], rtol=1e-14)

    ctrl = make_controller(cfg)
    x_in = np.array([0.05, 1.0, 0.9, 0.02])  # s = [(1 - .9) + 5 (0 - .05), (0 - .02) + 6 (1 - 1)]
    ctrl.step(0.0, x_in, ref_at(0.0))
    s0 = ctrl.s.copy()
    np.testing.assert_allclose(s0, [-0.15, -0.02], rtol=1e-12)
    ctrl.step(h, x_in, ref_at(h))
    np.testing.assert_allclose(ctrl.z, [h * -0.15 / 2.0, h * -0.02 / 0.5], rtol=1e-12)
    z1 = ctrl.z.copy()
    s1 = ctrl.s.copy()
    ctrl.step(2 * h, x_in, ref_at(2 * h))
    np.testing.assert_allclose(ctrl.z, z1 + h * np.clip(s1 / [2.0, 0.5], -1, 1), rtol=1e-12)
    # positive s inside the layer
    ctrl = make_controller(cfg)
    x_pos = np.array([-0.01, 1.0, 1.0, 0.0])  # s = [0 + 5 * 0.01, 0] = [0.05, 0]
    ctrl.step(0.0, x_pos, ref_at(0.0))
    ctrl.step(h, x_pos, ref_at(h))
    np.testing.assert_allclose(ctrl.z, [h * 0.05 / 2.0, 0.0], atol=1e-18)


def test_phi_on_fstc_changes_its_integral_term():
    h = 1e-3
    ctrl = make_controller(paper_config("FSTC").replace(phi=(1.0, 1.0)))
    x_in = np.array([0.05, 1.0, 0.9, 0.02])
    ctrl.step(0.0, x_in, ref_at(0.0))
    ctrl.step(h, x_in, ref_at(h))
    np.testing.assert_allclose(ctrl.z, h * np.array([-0.15, -0.02]), rtol=1e-12)


def test_bad_phi_names_the_field():
    with pytest.raises(ValueError, match="^phi: expected 2 numbers >= 0"):
        paper_config("IT2-AFSTC").replace(phi=(-1.0, 0.0))


# --- gamma_a = 0 ------------------------------------------------------------------------------

def test_gamma_a_zero_switches_the_integral_term_off():
    h = 1e-3
    ctrl = make_controller(paper_config("IT2-AFSTC").replace(gamma_a=(0.0, 0.0)))
    x = X0.copy()
    for k in range(50):
        ctrl.step(k * h, x, ref_at(k * h))
        x = x + h * np.concatenate([x[2:], 0.5 * ctrl.u])
    a_rows = ctrl.theta_gains[:2]
    np.testing.assert_array_equal(a_rows, 0.0)  # theta_a' = -0 * s z xi
    assert np.all(ctrl.z != 0.0)  # z still integrates, u_a = 0 * z
    np.testing.assert_array_equal(ctrl.gains[:, 0], 0.0)
    with pytest.raises(ValueError, match="^gamma_a: expected 2 numbers >= 0"):
        paper_config("IT2-AFSTC").replace(gamma_a=(-1.0, 0.0))


# --- G-hat projection (eq. 13 followed by the projection) ------------------------------------

def test_project_g_hat_hand_values():
    # two rules; row (i, j) = theta_g(i, j) per rule
    theta = np.array([
        [0.1, 3.0],    # g11: rule 0 below the floor + |g12|, rule 1 fine
        [-0.2, 0.5],   # g12
        [0.3, 0.0],    # g21
        [-1.0, -0.1],  # g22 with a negative diagonal sign kept: -1 fine, -0.1 too small
    ])
    out = project_g_hat(theta, 2, 2, [1.0, -1.0], 0.5)
    expected = theta.copy()
    expected[0, 0] = 0.5 + 0.2    # g_floor + |g12|
    expected[3, 1] = -(0.5 + 0.0)  # -(g_floor + |g21|)
    np.testing.assert_array_equal(out, expected)
    # a diagonal of the wrong sign is moved back across zero
    out = project_g_hat(np.array([[-2.0], [0.0], [0.0], [4.0]]), 2, 2, [1.0, 1.0], 0.5)
    np.testing.assert_array_equal(out.ravel(), [0.5, 0.0, 0.0, 4.0])
    # the input is not modified
    assert theta[0, 0] == 0.1


def test_projected_g_hat_keeps_sigma_min_for_every_convex_basis():
    rng = np.random.default_rng(3)
    for p, k in ((2, 2), (3, 3), (2, 3)):
        for _ in range(50):
            theta = rng.normal(0.0, 2.0, size=(p * k, 9))
            out = project_g_hat(theta, p, k, [1.0] * p, 0.4)
            xi = rng.dirichlet(np.ones(9))
            g = (out @ xi).reshape(p, k)
            assert np.linalg.svd(g, compute_uv=False)[-1] >= 0.4 / math.sqrt(p) - 1e-12
            assert np.all(np.diag(g[:, :p]) > 0)


def test_controller_applies_the_projection_after_the_euler_step():
    h = 1e-3
    # a huge gamma_g drives G-hat's diagonal down in one step; the floor holds it
    cfg = paper_config("IT2-AFSTC").replace(gamma_g=((1e5, 1e-9), (1e-9, 1e5)), g_floor=0.5,
                                            g_hat0=((0.6, 0.0), (0.0, 0.6)))
    free = make_controller(cfg.replace(g_floor=0.0))
    held = make_controller(cfg)
    x = np.array([1.2, 0.4, 5.0, -2.0])  # s_i u_i > 0: eq. 13 lowers both diagonals
    for c in (free, held):
        c.step(0.0, x, ref_at(0.0))
        c.step(h, x, ref_at(h))
    g_free = free.theta_g.reshape(2, 2, -1)
    g_held = held.theta_g.reshape(2, 2, -1)
    expected = project_g_hat(free.theta_g, 2, 2, [1.0, 1.0], 0.5).reshape(2, 2, -1)
    assert np.any(np.abs(g_free[0, 0]) < 0.5) or np.any(np.abs(g_free[1, 1]) < 0.5)
    np.testing.assert_array_equal(g_held, expected)
    assert held.sigma_min >= 0.5 / math.sqrt(2)
    with pytest.raises(ValueError, match="^g_floor: a projection keeping the sign"):
        cfg.replace(g_hat0=((0.0, 1.0), (1.0, 0.0)))
    with pytest.raises(ValueError, match="^g_floor: expected a number >= 0"):
        cfg.replace(g_floor=-1.0)


# --- velocity estimates ------------------------------------------------------------------------

def test_levant_step_hand_values():
    z0, z1, L, tau = 0.1, 0.2, 4.0, 1e-3
    for f, sgn in ((0.0, 1.0), (0.3, -1.0)):
        sigma = z0 - f
        v0 = -LEVANT_LAMBDA1 * math.sqrt(L * abs(sigma)) * sgn + z1
        a, b = levant_step(z0, z1, f, L, tau)
        assert a == pytest.approx(z0 + tau * v0, rel=1e-15)
        assert b == pytest.approx(z1 - tau * LEVANT_LAMBDA0 * L * sgn, rel=1e-15)
    assert levant_step(0.5, 0.2, 0.5, 4.0, 1e-3) == (0.5 + 1e-3 * 0.2, 0.2)
    assert (LEVANT_LAMBDA0, LEVANT_LAMBDA1) == (1.1, 1.5)


def test_levant_differentiates_a_sinusoid():
    tau, L = 1e-3, 2.0  # |d2/dt2 sin(2t)| <= 4 ... use f = sin t (|f''| <= 1 < L)
    z0, z1 = 0.0, 0.0
    errs = []
    for k in range(4000):
        t = k * tau
        if t >= 2.0:
            errs.append(abs(z1 - math.cos(t)))
        z0, z1 = levant_step(z0, z1, math.sin(t), L, tau)
    # Levant 2003: |z1 - f'| <= mu L tau after convergence; mu of order 10 here
    assert max(errs) < 10 * L * tau


def test_lowpass_step_hand_values():
    assert lowpass_step(1.0, 3.0, 0.01, 0.01) == pytest.approx(2.0)
    assert lowpass_step(1.0, 3.0, 0.01, 0.0) == 1.0
    assert lowpass_step(-1.0, -3.0, 0.03, 0.01) == pytest.approx(-1.5)


@pytest.mark.parametrize("velocity", ["lowpass", "levant"])
def test_controller_uses_the_velocity_estimate(velocity):
    h, tau, L = 1e-3, 0.02, 30.0
    cfg = paper_config("IT2-AFSTC").replace(velocity=velocity, vel_tau=tau, diff_lipschitz=L)
    ctrl = make_controller(cfg)
    x0 = np.array([0.1, 0.9, 0.5, -0.2])
    x1 = np.array([0.1005, 0.8998, 0.7, -0.1])
    ctrl.step(0.0, x0, ref_at(0.0))
    r0 = ref_at(0.0)
    v_first = x0[2:] if velocity != "levant" else np.zeros(2)
    np.testing.assert_allclose(ctrl.s, (r0[2:4] - v_first) + np.array([5.0, 6.0])
                               * (r0[:2] - x0[:2]), rtol=1e-13)
    ctrl.step(h, x1, ref_at(h))
    if velocity == "lowpass":
        v = [lowpass_step(a, b, tau, h) for a, b in zip(x0[2:], x1[2:])]
    else:
        v = [levant_step(q, 0.0, q, L, h)[1] for q in x0[:2]]
    r1 = ref_at(h)
    np.testing.assert_allclose(ctrl.s, (r1[2:4] - v) + np.array([5.0, 6.0]) * (r1[:2] - x1[:2]),
                               rtol=1e-12)


def test_controller_filters_the_errors():
    """err_tau: s is built from the low-passed errors e^(m) (first step: the raw error), after
    the velocity option; the paper's run is unchanged at err_tau = 0 (the default)."""
    h, tau = 1e-3, 0.02
    ctrl = make_controller(paper_config("IT2-AFSTC").replace(err_tau=tau))
    x0 = np.array([0.1, 0.9, 0.5, -0.2])
    x1 = np.array([0.1005, 0.8998, 0.7, -0.1])
    lam = np.array([5.0, 6.0])
    e0 = ref_at(0.0)[:4] - x0
    ctrl.step(0.0, x0, ref_at(0.0))
    np.testing.assert_allclose(ctrl.s, e0[2:] + lam * e0[:2], rtol=1e-13)
    ctrl.step(h, x1, ref_at(h))
    e1 = np.array([lowpass_step(a, b, tau, h) for a, b in zip(e0, ref_at(h)[:4] - x1)])
    np.testing.assert_allclose(ctrl.s, e1[2:] + lam * e1[:2], rtol=1e-12)
    np.testing.assert_allclose(ctrl.e, e1[:2], rtol=1e-12)
    with pytest.raises(ValueError, match="^err_tau: expected a number >= 0"):
        paper_config("IT2-AFSTC").replace(err_tau=-1e-3)


def test_velocity_options_validated():
    with pytest.raises(ValueError, match="^velocity: expected one of"):
        paper_config("IT2-AFSTC").replace(velocity="kalman")
    with pytest.raises(ValueError, match="^vel_tau: expected a number > 0"):
        paper_config("IT2-AFSTC").replace(velocity="lowpass", vel_tau=0.0)
    with pytest.raises(ValueError, match="^diff_lipschitz: expected a number > 0"):
        paper_config("IT2-AFSTC").replace(diff_lipschitz=math.nan)


def test_estimator_state_round_trips():
    cfg = paper_config("IT2-AFSTC").replace(velocity="levant", phi=(1.0, 1.0))
    a = make_controller(cfg)
    x = X0.copy()
    for k in range(5):
        a.step(k * 1e-3, x, ref_at(k * 1e-3))
    st = a.get_state()
    b = make_controller(cfg)
    b.set_state(st)
    for k in range(5, 10):
        ua = a.step(k * 1e-3, x, ref_at(k * 1e-3))
        ub = b.step(k * 1e-3, x, ref_at(k * 1e-3))
        np.testing.assert_array_equal(ua, ub)

"""The three controllers: configuration, the control law, adaptation, state, bad input."""

import json
import math

import numpy as np
import pytest

from fmu_controller.approximator import AdaptiveFuzzySystem
from fmu_controller.bank import BankSystem, FuzzyBank
from fmu_controller.controllers import (
    ControllerConfig,
    config_from_dict,
    make_controller,
    paper_config,
    pinv_apply,
    sliding_surface_weights,
)
from fmu_controller.membership import gaussian_partition, make_partition
from fmu_controller.rulebase import GridRuleBase

X0 = np.array([1.2, 0.4, 0.0, 0.0])


def ref_at(t):
    return np.array([math.sin(t), math.cos(t), math.cos(t), -math.sin(t), -math.sin(t),
                     -math.cos(t)])


def double_integrator_run(ctrl, steps, h=1e-3, x0=X0, g=((1.5, 0.2), (0.1, 4.0))):
    """Euler-simulated q'' = G u + small coupling: enough to exercise the controller."""
    x = x0.copy()
    g = np.array(g)
    us = []
    for k in range(steps):
        t = k * h
        u = ctrl.step(t, x, ref_at(t))
        acc = g @ u - 0.5 * np.sin(x[:2])
        x = x + h * np.concatenate([x[2:], acc])
        us.append(u)
    return np.array(us), x


# --- the bank against independent per-system evaluation ---------------------------------------

@pytest.mark.parametrize("interval, method", [(True, "km"), (True, "eiasc"), (True, "nt"),
                                              (False, "km")])
def test_bank_equals_separate_systems(interval, method):
    rng = np.random.default_rng(0)
    parts4 = [make_partition("gauss_std", r, it2=interval) for r in (1.5, 1.5, 2.0, 2.0)]
    part1 = make_partition("gauss_std", 1.0, it2=interval)
    systems = [BankSystem("F", (0, 1, 2, 3), tuple(parts4), 2, (0.0, 0.0)),
               BankSystem("G", (0, 1), tuple(parts4[:2]), 4, (2.0, 0.0, 0.0, 6.0)),
               BankSystem("a", (4,), (part1,), 1, (0.0,)),
               BankSystem("b", (5,), (part1,), 1, (0.0,))]
    bank = FuzzyBank(systems, interval=interval, type_reduction=method)
    separate = [AdaptiveFuzzySystem(GridRuleBase(list(s.partitions)), s.n_rows, 0.0, interval,
                                    method) for s in systems]
    for _ in range(30):
        theta = bank.theta0 + rng.normal(size=bank.theta0.shape)
        v = rng.uniform(-2.5, 2.5, size=6)
        y, xi, _ = bank.evaluate(v, theta)
        assert xi.shape == (bank.size,) == theta.shape
        for s, afs in zip(systems, separate):
            entries = bank.system_slice(s.name)
            th = theta[entries].reshape(s.n_rows, s.n_rules)
            y_ref, xi_ref, _ = afs.evaluate(v[list(s.slots)], th)
            np.testing.assert_allclose(y[bank.rows[s.name]], y_ref, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(xi[entries].reshape(s.n_rows, s.n_rules), xi_ref,
                                       rtol=1e-12, atol=1e-14)


def test_bank_warm_start_changes_no_bit():
    a, b = make_controller("IT2-AFSTC"), make_controller("IT2-AFSTC")
    x = X0.copy()
    for k in range(300):
        t = k * 1e-3
        b.bank._mask = None  # cold start every step
        ua, ub = a.step(t, x, ref_at(t)), b.step(t, x, ref_at(t))
        assert ua.tolist() == ub.tolist()
        x = x + 1e-3 * np.concatenate([x[2:], [ua[0] / 2, ua[1] / 6]])
    assert a.theta.tolist() == b.theta.tolist()


# --- configuration ------------------------------------------------------------------------------

def test_paper_table_1():
    it2, fstc, fsmc = paper_config("IT2-AFSTC"), paper_config("FSTC"), paper_config("FSMC")
    assert it2.lam == fstc.lam == fsmc.lam == (5.0, 6.0)
    assert it2.gamma_f == (130.0, 140.0) and fstc.gamma_f == (225.0, 230.0)
    assert fsmc.gamma_f == (220.0, 227.0)
    assert it2.gamma_g == ((0.005, 0.003), (0.002, 0.004))
    assert fstc.gamma_g == ((0.006, 0.002), (0.001, 0.004))
    assert fsmc.gamma_g == ((0.005, 0.002), (0.001, 0.003))
    assert it2.gamma_a == (2800.0, 2880.0) and it2.gamma_b == (200.0, 120.0)
    assert fstc.alpha == (2.0, 3.0) and fstc.beta == (6.0, 7.0) and fsmc.mu == (2.5, 2.2)
    assert paper_config("FSTC-high").alpha == (7.0, 8.0)
    assert paper_config("FSTC-high").beta == (12.0, 15.0)
    assert paper_config("FSMC-high").mu == (5.0, 7.0)
    assert it2.fuzzy == "it2" and fstc.fuzzy == fsmc.fuzzy == "t1"
    assert it2.g_hat0 == ((2.0, 0.0), (0.0, 6.0))
    with pytest.raises(ValueError, match="name"):
        paper_config("PID")


def test_config_round_trips_through_json():
    cfg = paper_config("FSTC").replace(u_max=50.0)
    again = config_from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert again == cfg
    with pytest.raises(ValueError, match="unknown field"):
        config_from_dict({"lamda": [1, 2]})


@pytest.mark.parametrize("change, field", [
    ({"lam": (5.0, 0.0)}, "lam"),
    ({"lam": (5.0,)}, "lam"),
    ({"gamma_f": (-1.0, 2.0)}, "gamma_f"),
    ({"gamma_g": ((0.1, 0.1), (0.1, -0.1))}, "gamma_g"),  # 0 allowed: "do not adapt"
    ({"gamma_a": (1.0, math.nan)}, "gamma_a"),
    ({"k": 1}, "k"),
    ({"g_hat0": ((1.0, 0.0),)}, "g_hat0"),
    ({"state_radius": (1.0, 1.0, 1.0)}, "state_radius"),
    ({"state_radius": (1.0, 1.0, 1.0, -1.0)}, "state_radius"),
    ({"reaching": "twisting"}, "reaching"),
    ({"type_reduction": "centroid"}, "type_reduction"),
    ({"fou": (0.5, 0.3)}, "fou"),
    ({"f_inputs": (0, 7)}, "f_inputs"),
    ({"u_max": 0.0}, "u_max"),
    ({"n": 0}, "n"),
])
def test_bad_config_names_the_field(change, field):
    with pytest.raises(ValueError, match=rf"^{field}"):
        ControllerConfig(**change)


# --- the control law ------------------------------------------------------------------------------

def test_sliding_surface_weights_binomial():
    lam = np.array([2.0, 3.0])
    w = sliding_surface_weights(lam, 3)  # s = e'' + 2 lam e' + lam^2 e
    np.testing.assert_allclose(w, [lam**2, 2 * lam, [1.0, 1.0]])
    np.testing.assert_allclose(sliding_surface_weights(lam, 2), [lam, [1.0, 1.0]])


def test_pinv_closed_form_matches_numpy():
    rng = np.random.default_rng(1)
    for _ in range(200):
        g = rng.normal(size=(2, 2))
        v = rng.normal(size=2)
        u, smin = pinv_apply(g, v)
        np.testing.assert_allclose(u, np.linalg.pinv(g, rcond=1e-6) @ v, rtol=1e-9, atol=1e-12)
        assert smin == pytest.approx(np.linalg.svd(g, compute_uv=False)[-1], rel=1e-9)
    singular = np.array([[1.0, 2.0], [2.0, 4.0]])
    u, smin = pinv_apply(singular, np.array([1.0, 1.0]))
    np.testing.assert_allclose(u, np.linalg.pinv(singular) @ [1.0, 1.0], atol=1e-12)
    assert smin < 1e-12
    wide = rng.normal(size=(1, 3))
    u, _ = pinv_apply(wide, np.array([2.0]))
    np.testing.assert_allclose(wide @ u, [2.0], atol=1e-12)


def test_first_step_uses_initial_estimates():
    ctrl = make_controller("IT2-AFSTC")
    r = ref_at(0.0)
    u = ctrl.step(0.0, X0, r)
    e = r[:2] - X0[:2]
    de = r[2:4] - X0[2:]
    np.testing.assert_allclose(ctrl.e, e)
    np.testing.assert_allclose(ctrl.s, de + np.array([5.0, 6.0]) * e)
    np.testing.assert_allclose(ctrl.g_hat, [[2.0, 0.0], [0.0, 6.0]], atol=1e-14)
    np.testing.assert_allclose(ctrl.f_hat, 0.0, atol=1e-15)
    # theta_a = theta_b = 0 and z = 0: u_ST = 0, so u = G0^-1 (qdd_d + lam e')
    expected = np.linalg.solve([[2.0, 0.0], [0.0, 6.0]], r[4:] + np.array([5.0, 6.0]) * de)
    np.testing.assert_allclose(u, expected, rtol=1e-13)
    assert ctrl.sigma_min == pytest.approx(2.0)


def test_adaptation_laws_follow_eq_13_and_24():
    ctrl = make_controller("IT2-AFSTC")
    h = 1e-3
    ctrl.step(0.0, X0, ref_at(0.0))
    s0, u0, th0 = ctrl.s.copy(), ctrl.u.copy(), ctrl.theta.copy()
    bank = ctrl.bank
    _, xi, _ = bank.evaluate(np.concatenate([X0, s0]), th0)
    ctrl.step(h, X0, ref_at(h))
    d = (ctrl.theta - th0) / h

    def rows(name, values):  # (rows, rules) view of a system's entries
        sys_ = next(s for s in bank.systems if s.name == name)
        return values[bank.system_slice(name)].reshape(sys_.n_rows, sys_.n_rules)

    np.testing.assert_allclose(rows("F", d), -np.array([[130.0], [140.0]]) * s0[:, None]
                               * rows("F", xi), rtol=1e-6, atol=1e-9)
    gam_g = np.array([0.005, 0.003, 0.002, 0.004])
    su = np.outer(s0, u0).ravel()
    np.testing.assert_allclose(rows("G", d), -(gam_g * su)[:, None] * rows("G", xi),
                               rtol=1e-6, atol=1e-12)
    # z started at 0, so theta_a does not move in the first period; theta_b' = -g_b s |s|^.5 xi
    np.testing.assert_allclose(rows("a[1]", d), 0.0, atol=1e-12)
    np.testing.assert_allclose(rows("b[1]", d), -200.0 * s0[0] * abs(s0[0]) ** 0.5
                               * rows("b[1]", xi), rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(ctrl.z, np.sign(s0) * h)


def test_elapsed_period_drives_the_integrators():
    a, b = make_controller("FSTC"), make_controller("FSTC")
    a.step(0.0, X0, ref_at(0.0))
    b.step(0.0, X0, ref_at(0.0))
    a.step(2e-3, X0, ref_at(0.0))
    b.step(1e-3, X0, ref_at(0.0))
    np.testing.assert_allclose(a.z, 2 * b.z)
    with pytest.raises(ValueError, match="^t: expected t >="):
        a.step(1e-3, X0, ref_at(0.0))


@pytest.mark.parametrize("name", ["IT2-AFSTC", "FSTC", "FSMC"])
def test_closed_loop_converges_on_a_double_integrator(name):
    ctrl = make_controller(name)
    double_integrator_run(ctrl, 4000)
    assert np.all(np.abs(ctrl.e) < 0.05), ctrl.e


def test_general_class_order_3_one_output_two_inputs():
    """n = 3, p = 1, k = 2: x''' = g . u, tracked through the pseudo-inverse."""
    cfg = ControllerConfig(
        name="chain", n=3, p=1, k=2, lam=(3.0,), gamma_f=(5.0,), gamma_g=((0.001, 0.001),),
        gamma_a=(50.0,), gamma_b=(20.0,), g_hat0=((1.0, 0.5),), state_radius=(2.0, 2.0, 2.0),
        s_radius=(1.0,),
    )
    ctrl = make_controller(cfg)
    x = np.array([0.5, 0.0, 0.0])
    h = 1e-3
    for k in range(8000):
        t = k * h
        r = np.array([math.sin(t), math.cos(t), -math.sin(t), -math.cos(t)])
        u = ctrl.step(t, x, r)
        x = x + h * np.array([x[1], x[2], 1.2 * u[0] + 0.4 * u[1]])
    assert abs(ctrl.e[0]) < 0.02
    assert ctrl.g_hat.shape == (1, 2)


# --- state -------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["IT2-AFSTC", "FSTC", "FSMC"])
def test_state_save_restore_replays_bit_identically(name):
    ctrl = make_controller(name)
    double_integrator_run(ctrl, 200)
    saved = json.loads(json.dumps(ctrl.get_state()))
    x = np.array([0.3, -0.2, 0.1, 0.05])
    first = [ctrl.step(0.2 + k * 1e-3, x, ref_at(k * 1e-3)).tolist() for k in range(50)]
    after = ctrl.get_state()
    fresh = make_controller(name)
    fresh.set_state(saved)
    again = [fresh.step(0.2 + k * 1e-3, x, ref_at(k * 1e-3)).tolist() for k in range(50)]
    assert first == again
    assert fresh.get_state() == after
    fresh.reset()
    assert fresh.get_state() == make_controller(name).get_state()


def test_set_state_rejects_a_foreign_state():
    with pytest.raises(ValueError, match="state"):
        make_controller("FSTC").set_state(make_controller("IT2-AFSTC").get_state() | {"z": [0]})
    with pytest.raises(ValueError, match="missing entry"):
        make_controller("FSTC").set_state({})


# --- bad measurements and options -------------------------------------------------------------

@pytest.mark.parametrize("which, index", [("x", 2), ("ref", 5)])
def test_non_finite_measurement_leaves_state_untouched(which, index):
    ctrl = make_controller("IT2-AFSTC")
    double_integrator_run(ctrl, 50)
    before = ctrl.get_state()
    x, r = X0.copy(), ref_at(0.05)
    (x if which == "x" else r)[index] = math.nan
    with pytest.raises(ValueError, match=rf"^{which}\[{index}\]: expected a finite value"):
        ctrl.step(0.05, x, r)
    assert ctrl.get_state() == before
    with pytest.raises(ValueError, match="^t:"):
        ctrl.step(math.inf, X0, ref_at(0.0))
    with pytest.raises(ValueError, match="x: expected shape"):
        ctrl.step(0.05, X0[:3], r)


def test_hold_option_returns_the_last_control():
    ctrl = make_controller(paper_config("IT2-AFSTC").replace(on_invalid="hold"))
    u = ctrl.step(0.0, X0, ref_at(0.0))
    before = ctrl.get_state()
    held = ctrl.step(1e-3, np.full(4, math.inf), ref_at(1e-3))
    assert held.tolist() == u.tolist() and ctrl.get_state() == before


def test_saturation_dead_zone_leakage_projection():
    ctrl = make_controller(paper_config("IT2-AFSTC").replace(u_max=1.0))
    assert np.all(np.abs(ctrl.step(0.0, X0, ref_at(0.0))) <= 1.0)

    ctrl = make_controller(paper_config("IT2-AFSTC").replace(dead_zone=100.0))
    double_integrator_run(ctrl, 100)
    np.testing.assert_array_equal(ctrl.theta, ctrl.bank.theta0)  # |s| < 100: no adaptation

    plain = make_controller("IT2-AFSTC")
    leaky = make_controller(paper_config("IT2-AFSTC").replace(leakage=5.0))
    double_integrator_run(plain, 1500)
    double_integrator_run(leaky, 1500)
    assert np.abs(leaky.theta_f).sum() < np.abs(plain.theta_f).sum()

    bounded = make_controller(paper_config("IT2-AFSTC").replace(theta_bound=0.5))
    double_integrator_run(bounded, 500)
    assert np.abs(bounded.theta).max() <= 0.5


def test_inspection_shapes():
    ctrl = make_controller("IT2-AFSTC")
    ctrl.step(0.0, X0 * 3, ref_at(0.0))
    assert ctrl.theta_f.shape == (2, 81) and ctrl.theta_g.shape == (4, 9)
    assert ctrl.theta_gains.shape == (4, 3) and ctrl.gains.shape == (2, 2)
    # q1 = 3.6 > pi/2 (F-hat and G-hat inputs), q2 = 1.2 is inside; s = (-17, -1.2) lies outside
    # [-1, 1] for both the a and the b systems: 2 + 4
    assert ctrl.clipped_count == 6
    assert make_controller("FSMC").gains.tolist() == [[2.5, 0.0], [2.2, 0.0]]


def test_baselines_use_type1_sets():
    ctrl = make_controller("FSTC")
    assert not ctrl.bank.interval
    part = ctrl.bank.systems[0].partitions[0]
    assert part.sigma_lower == part.sigma_upper == (0.4 * np.pi / 2,) * 3
    assert gaussian_partition(np.pi / 2).sigma_lower == (0.3 * np.pi / 2,) * 3

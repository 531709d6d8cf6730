"""The laws and the reported quantities pinned against independent, hand-computed values.

Oracles: every fuzzy system of a controller's bank re-evaluated on its own with
:class:`~fmu_controller.approximator.AdaptiveFuzzySystem` (the grid rule base's firing and
:func:`~fmu_controller.type_reduction.type_reduce`'s basis, no bank code), the README's formula
of the reported gains, and the adaptation laws of eqs 13 and 24 written out by hand. The cases
sit where a bug shows: the first steps (every theta row still constant, so every rule is tied),
rows with exact ties, and both signs of ``s``.
"""

import math

import numpy as np
import pytest

from fmu_controller.approximator import AdaptiveFuzzySystem
from fmu_controller.bank import BankSystem, FuzzyBank
from fmu_controller.controllers import make_controller, paper_config, sliding_surface_weights
from fmu_controller.membership import make_partition
from fmu_controller.rulebase import GridRuleBase
from fmu_controller.type_reduction import basis_at_ends, type_reduce

H = 1e-3
X0 = np.array([1.2, 0.4, 0.0, 0.0])
EPS = np.finfo(float).eps


def ref_at(t):
    return np.array([math.sin(t), math.cos(t), math.cos(t), -math.sin(t), -math.sin(t),
                     -math.cos(t)])


def inputs_at(k):
    """A state sweeping both signs of e and e' (so s_1, s_2 change sign several times)."""
    t = k * H
    x = [0.9 * math.sin(7 * t) + math.sin(t), math.cos(t) + 0.6 * math.cos(5 * t),
         math.cos(t) + 3.0 * math.cos(7 * t), -math.sin(t) - 2.0 * math.sin(5 * t)]
    return np.array(x), ref_at(t)


def separate_systems(bank):
    """One AdaptiveFuzzySystem per bank system (same sets, evaluated without the bank)."""
    return {s.name: (s, AdaptiveFuzzySystem(GridRuleBase(list(s.partitions)), s.n_rows, 0.0,
                                            bank.interval, bank.type_reduction))
            for s in bank.systems}


def separate_eval(bank, v, theta):
    """``{name: (y (rows,), xi (rows, rules))}`` of every system evaluated on its own."""
    out = {}
    for name, (s, afs) in separate_systems(bank).items():
        th = theta[bank.system_slice(name)].reshape(s.n_rows, s.n_rules)
        y, xi, _ = afs.evaluate(np.asarray(v)[list(s.slots)], th)
        out[name] = (y, xi)
    return out


def bank_view(bank, name, flat):
    s = next(s for s in bank.systems if s.name == name)
    return flat[bank.system_slice(name)].reshape(s.n_rows, s.n_rules)


# --- the bank at constant rows and with exact ties ---------------------------------------------

@pytest.mark.parametrize("name", ["IT2-AFSTC", "FSTC"])
def test_bank_equals_separate_systems_at_the_initial_constant_rows(name):
    """theta = theta0: every row constant (F, a, b at 0; G at 2, 0, 0, 6), every rule tied."""
    ctrl = make_controller(name)
    bank = ctrl.bank
    rng = np.random.default_rng(14)
    for _ in range(40):
        v = np.concatenate([rng.uniform(-2.0, 2.0, 4), rng.uniform(-1.2, 1.2, 2)])
        y, xi, _ = bank.evaluate(v, bank.theta0)
        for sys_name, (y_ref, xi_ref) in separate_eval(bank, v, bank.theta0).items():
            np.testing.assert_allclose(y[bank.rows[sys_name]], y_ref, rtol=1e-13, atol=1e-15,
                                       err_msg=f"y of {sys_name} at v={v.tolist()}")
            np.testing.assert_allclose(bank_view(bank, sys_name, xi), xi_ref, rtol=1e-12,
                                       atol=1e-15, err_msg=f"xi of {sys_name} at v={v.tolist()}")


def test_bank_equals_separate_systems_with_exact_ties():
    """Rows of small integers: many rules share theta, some equal the end values exactly."""
    parts4 = [make_partition("gauss_std", r) for r in (1.5, 1.5, 2.0, 2.0)]
    part1 = make_partition("gauss_std", 1.0)
    systems = [BankSystem("F", (0, 1, 2, 3), tuple(parts4), 2, (0.0, 0.0)),
               BankSystem("G", (0, 1), tuple(parts4[:2]), 4, (2.0, 0.0, 0.0, 6.0)),
               BankSystem("a", (4,), (part1,), 1, (0.0,)),
               BankSystem("b", (5,), (part1,), 1, (0.0,))]
    bank = FuzzyBank(systems, interval=True, type_reduction="km")
    rng = np.random.default_rng(7)
    for trial in range(40):
        theta = rng.integers(-2, 3, size=bank.size).astype(float)
        if trial % 4 == 0:  # a row constant but for one rule
            theta[bank.system_slice("G")] = 3.0
            theta[bank.system_slice("G").start] = -1.0
        v = rng.uniform(-2.5, 2.5, 6)
        y, xi, _ = bank.evaluate(v, theta)
        for sys_name, (y_ref, xi_ref) in separate_eval(bank, v, theta).items():
            np.testing.assert_allclose(y[bank.rows[sys_name]], y_ref, rtol=1e-12, atol=1e-14,
                                       err_msg=f"y of {sys_name}, trial {trial}")
            np.testing.assert_allclose(bank_view(bank, sys_name, xi), xi_ref, rtol=1e-12,
                                       atol=1e-15, err_msg=f"xi of {sys_name}, trial {trial}")


def test_tie_tolerance_is_64_ulps_of_max_abs_theta():
    """README: a rule within 64 ulps of max |theta| of the end value counts as tied (left)."""
    wl = np.array([[0.2, 0.3, 0.4]])
    wu = np.array([[0.6, 0.7, 0.9]])
    scale = 4.0  # max |theta| of the row
    for ulps, tied in ((32, True), (63, True), (66, False), (200, False)):
        th = np.array([[-scale, 1.0 + ulps * EPS * scale, scale]])
        y = np.array([1.0])
        xi_l, xi_r = basis_at_ends(wl, wu, th, y, y)
        # left end: tied rules take the upper firing; right end: the lower one
        w_l = np.array([0.6, 0.7 if tied else 0.3, 0.4])
        w_r = np.array([0.2, 0.3 if tied else 0.7, 0.9])
        np.testing.assert_array_equal(xi_l[0], w_l / w_l.sum(), err_msg=f"{ulps} ulps")
        np.testing.assert_array_equal(xi_r[0], w_r / w_r.sum(), err_msg=f"{ulps} ulps")


def test_constant_row_basis_is_the_documented_tie_value():
    """type_reduction's doc: at a constant row xi = (w_upper/sum + w_lower/sum) / 2, so y = c."""
    rng = np.random.default_rng(3)
    for c in (0.0, 2.0, 6.0, -3.7, 1e-3):
        wl = rng.uniform(0.05, 0.5, 9)
        wu = wl + rng.uniform(0.0, 0.5, 9)
        y_l, y_r, xi_l, xi_r = type_reduce(wl, wu, np.full(9, c))
        np.testing.assert_allclose(xi_l, wu / wu.sum(), rtol=1e-15, atol=1e-17)
        np.testing.assert_allclose(xi_r, wl / wl.sum(), rtol=1e-15, atol=1e-17)
        assert abs(y_l - c) <= 4 * EPS * abs(c) and abs(y_r - c) <= 4 * EPS * abs(c)


# --- the first steps by hand (constant theta, every law's sign) --------------------------------

@pytest.mark.parametrize("name", ["IT2-AFSTC", "FSTC", "FSMC"])
def test_first_two_steps_by_hand(name):
    """Step 0 at theta0 and the theta of step 1, from the separate systems and eqs 7, 13, 24."""
    cfg = paper_config(name)
    ctrl = make_controller(cfg)
    bank = ctrl.bank
    lam = np.array(cfg.lam)
    x, r = X0, ref_at(0.0)
    u = ctrl.step(0.0, x, r)
    e, de = r[:2] - x[:2], r[2:4] - x[2:]
    s = de + lam * e  # eq. 7, n = 2
    np.testing.assert_array_equal(ctrl.s, s)
    v = np.concatenate([x, s / np.array(cfg.s_radius)])
    sep = separate_eval(bank, v, bank.theta0)
    f_hat, g_hat = sep["F"][0], sep["G"][0].reshape(2, 2)
    np.testing.assert_allclose(ctrl.f_hat, f_hat, atol=1e-15)
    np.testing.assert_allclose(ctrl.g_hat, g_hat, rtol=1e-14, atol=1e-15)
    # z = 0 at step 0, so u_ST = -b |s|^.5 sign(s) (FSTC), -mu sign(s) (FSMC), 0 (IT2: theta 0)
    if cfg.reaching == "super_twisting":
        u_st = -np.array(cfg.beta) * np.sqrt(np.abs(s)) * np.sign(s)
    elif cfg.reaching == "sign":
        u_st = -np.array(cfg.mu) * np.sign(s)
    else:
        u_st = np.zeros(2)
    u_ref = np.linalg.solve(g_hat, r[4:] - f_hat + lam * de - u_st)
    np.testing.assert_allclose(u, u_ref, rtol=1e-13)

    ctrl.step(H, x, ref_at(H))
    gf, gg = np.array(cfg.gamma_f), np.ravel(cfg.gamma_g)
    expected = {"F": -H * (gf * s)[:, None] * sep["F"][1],
                "G": -H * (gg * np.outer(s, u).ravel())[:, None] * sep["G"][1]}
    if cfg.reaching == "fuzzy_super_twisting":
        for i in range(2):  # theta_a' = -g_a s z xi_a (z = 0 in step 0); theta_b' = -g_b s|s|^.5
            expected[f"a[{i + 1}]"] = np.zeros((1, 3))
            expected[f"b[{i + 1}]"] = (-H * cfg.gamma_b[i] * s[i] * math.sqrt(abs(s[i]))
                                       * sep[f"b[{i + 1}]"][1])
    for sys_name, d in expected.items():
        moved = bank_view(bank, sys_name, ctrl.theta - bank.theta0)
        # theta - theta0 cancels: allow the rounding of theta0 (a few ulps of 6 at most)
        floor = 8 * EPS * np.abs(bank_view(bank, sys_name, bank.theta0)).max()
        np.testing.assert_allclose(moved, d, rtol=1e-9, atol=floor + 1e-18, err_msg=sys_name)
        assert np.abs(d).max() > 0 or sys_name.startswith("a")
    np.testing.assert_array_equal(ctrl.z, np.sign(s) * H)


def test_sliding_surface_weights_are_binomial_for_n_up_to_5():
    lam = np.array([1.7, 3.0])
    for n in range(1, 6):
        w = sliding_surface_weights(lam, n)
        for m in range(n):  # (d/dt + lam)^(n-1): e^(m) has weight C(n-1, m) lam^(n-1-m)
            np.testing.assert_allclose(w[m], math.comb(n - 1, m) * lam ** (n - 1 - m),
                                       rtol=1e-15, err_msg=f"n={n}, m={m}")


def test_order_3_surface_and_delta_by_hand():
    """n = 3, p = 1: s = e'' + 2 lam e' + lam^2 e, delta = 2 lam e'' ... (eqs 7, 8) via u."""
    cfg = paper_config("FSTC").replace(
        name="o3", n=3, p=1, k=1, lam=(2.0,), gamma_f=(10.0,), gamma_g=((0.01,),),
        alpha=(1.0,), beta=(2.0,), mu=(1.0,), g_hat0=((3.0,),), state_radius=(2.0, 2.0, 2.0),
        s_radius=(1.0,), f_inputs=None, g_inputs=None, gamma_a=None, gamma_b=None)
    ctrl = make_controller(cfg)
    x = np.array([0.3, -0.2, 0.5])
    r = np.array([0.1, 0.4, -0.6, 0.9])
    e = r[:3] - x
    ctrl.step(0.0, x, r)
    s = e[2] + 4.0 * e[1] + 4.0 * e[0]
    assert ctrl.s[0] == pytest.approx(s, rel=1e-15)
    delta = 4.0 * e[1] + 4.0 * e[2]  # sum_{m>=1} a_(m-1) e^(m): a = (4, 4, 1)
    g_hat = ctrl.g_hat[0, 0]
    f_hat = ctrl.f_hat[0]
    u_st = -2.0 * math.sqrt(abs(s)) * math.copysign(1.0, s)
    assert ctrl.u[0] == pytest.approx((r[3] - f_hat + delta - u_st) / g_hat, rel=1e-13)


# --- the reported gains (README "Decisions") ---------------------------------------------------

def test_reported_gains_follow_the_documented_formula_for_both_signs_of_s():
    """gains[i] = [a_i, b_i], a = -(xi_a . theta_a), b = -(xi_b . theta_b) sign(s_i)."""
    cfg = paper_config("IT2-AFSTC")
    ctrl = make_controller(cfg)
    bank = ctrl.bank
    signs = set()
    for k in range(400):
        x, r = inputs_at(k)
        ctrl.step(k * H, x, r)
        s = ctrl.s
        sr = s / np.array(cfg.s_radius)
        expected = np.zeros((2, 2))
        for i in range(2):
            for j, ab in enumerate("ab"):
                sys_, afs = separate_systems(bank)[f"{ab}[{i + 1}]"]
                th = ctrl.system_theta(f"{ab}[{i + 1}]")
                y, _, _ = afs.evaluate(np.array([sr[i]]), th)
                sgn = 1.0 if (ab == "a" or s[i] >= 0) else -1.0
                expected[i, j] = -y[0] * sgn
            signs.add((i, bool(s[i] > 0), bool(np.abs(expected[i, 1]) > 1e-6)))
        np.testing.assert_allclose(ctrl.gains, expected, rtol=1e-11, atol=1e-14,
                                   err_msg=f"step {k}, s={s.tolist()}")
    # both signs of s were met with learned (non-zero) b gains, on both joints
    assert {(i, pos, True) for i in range(2) for pos in (False, True)} <= signs, signs


def test_baseline_gains_are_the_fixed_ones():
    fstc, fsmc = make_controller("FSTC"), make_controller("FSMC")
    for k in range(50):
        x, r = inputs_at(k)
        fstc.step(k * H, x, r)
        fsmc.step(k * H, x, r)
        np.testing.assert_array_equal(fstc.gains, [[2.0, 6.0], [3.0, 7.0]])
        np.testing.assert_array_equal(fsmc.gains, [[2.5, 0.0], [2.2, 0.0]])


# --- saturation --------------------------------------------------------------------------------

def test_u_max_clips_both_sides_on_every_step():
    """Each step: u of the saturated controller = clip(u of an unsaturated twin in the same
    state); both bounds are met over the run, and unclipped values pass through unchanged."""
    u_max = 3.0
    sat = make_controller(paper_config("IT2-AFSTC").replace(u_max=u_max))
    free = make_controller(paper_config("IT2-AFSTC"))
    hits = {"low": 0, "high": 0, "inside": 0}
    for k in range(600):
        x, r = inputs_at(k)
        free.set_state(sat.get_state())
        u = sat.step(k * H, x, r)
        u_free = free.step(k * H, x, r)
        np.testing.assert_array_equal(u, np.clip(u_free, -u_max, u_max), err_msg=f"step {k}")
        hits["low"] += int(np.sum(u_free < -u_max))
        hits["high"] += int(np.sum(u_free > u_max))
        hits["inside"] += int(np.sum(np.abs(u_free) < u_max))
    assert min(hits.values()) > 20, hits


def test_reported_b_gain_at_s_exactly_zero_uses_sign_plus_one():
    """reaching.FuzzySuperTwisting.gains: ``sign(0) = +1``, so b = -(xi_b . theta_b) at s = 0."""
    cfg = paper_config("IT2-AFSTC")
    ctrl = make_controller(cfg)
    for k in range(200):
        x, r = inputs_at(k)
        ctrl.step(k * H, x, r)
    k = 200
    r = ref_at(k * H)
    ctrl.step(k * H, np.concatenate([r[:2], r[2:4]]), r)  # x = x_d: e = e' = 0, s = 0
    assert ctrl.s.tolist() == [0.0, 0.0]
    for i in range(2):
        _, afs = separate_systems(ctrl.bank)[f"b[{i + 1}]"]
        th = ctrl.system_theta(f"b[{i + 1}]")
        y, _, _ = afs.evaluate(np.array([0.0]), th)
        assert abs(y[0]) > 1e-6
        assert ctrl.gains[i, 1] == pytest.approx(-y[0], rel=1e-12)

"""The native controller math (fmu_controller/c/) against the numpy Controller, per step.

Oracle: :class:`fmu_controller.controllers.Controller`. The C code is compiled per
configuration with a test-only shim and called through ctypes (``tests/_native_controller.py``).
Relative differences per quantity: ``max_i |c_i - numpy_i| / max(|numpy_i|, scale_i)``, where
the scale of a sum is the sum of its terms' magnitudes (F-hat, G-hat, the gain systems, u =
G^+ rhs, the rates; see ``_term_scales``): numpy's pairwise sums, SIMD exp and BLAS products
round differently from C (DESIGN.md section 6), and a sum that cancels to near zero is judged
by the size of what cancelled. Every other quantity (s, e, theta, z, sigma_min) and, along the
paper run, u too are compared norm-wise: ``max|c - numpy| / max|numpy|``.

* random states (thousands over all shapes): the numpy controller's state (theta, pending
  rates, z, sign(s), t, the KM warm start) is copied into the C controller, both step from the
  same inputs (inside and outside the universes), and u, s, e, the bank outputs, the gains,
  sigma_min, clipped_count and the updated parameters (theta, rates) must agree within 1e-12;
  then both go on for a few steps on their own (warm starts, each side its own);
* the recorded paper run (numpy closed loop with the paper's arm): its inputs replayed open
  loop into a C controller give u within 1e-10 N.m at every step, and every 10th step the
  numpy state copied into a C probe gives the per-step 1e-12;
* the model file (controller_model.c) at the model.h level: a non-finite input and bad
  parameters give the right status and a message naming the variable and the value.
"""

from __future__ import annotations

import math
import shutil
import subprocess
import sys

import numpy as np
import pytest
import tomllib
from _native_controller import (
    C_DIR,
    ROOT,
    NativeController,
    NativeModel,
    build_library,
    build_model_library,
    write_model_headers,
)

from fmu_controller.config import ControllerConfig, config_from_dict, paper_config
from fmu_controller.controllers import Controller
from fmu_controller.native_config import check_supported, render_controller_config

TOL = 1e-12

_PENDULUM = tomllib.loads((ROOT / "examples" / "pendulum_it2afstc.toml").read_text())


def _n3p1k2(**kw) -> ControllerConfig:
    base = dict(name="n3-p1-k2", n=3, p=1, k=2, lam=(3.0,), gamma_f=(60.0,),
                gamma_g=((0.01, 0.02),), gamma_a=(500.0,), gamma_b=(80.0,), alpha=(2.0,),
                beta=(5.0,), mu=(2.0,), g_hat0=((2.0, 1.0),), state_radius=(1.5, 2.0, 3.0),
                s_radius=(2.0,))
    base.update(kw)
    return ControllerConfig(**base)


SHAPES = {
    "paper-IT2-AFSTC": paper_config("IT2-AFSTC"),
    "paper-FSTC": paper_config("FSTC"),
    "paper-FSMC": paper_config("FSMC"),
    "n3-p1-k2-IT2": _n3p1k2(),
    "n3-p1-k2-FSTC": _n3p1k2(name="n3-FSTC", reaching="super_twisting", fuzzy="t1"),
    "p1-k1-IT2": config_from_dict(_PENDULUM["controller"]),
    "p1-k1-FSMC": config_from_dict({**_PENDULUM["controller"], "reaching": "sign",
                                    "fuzzy": "t1"}),
    "p2-k3-inputs-IT2": ControllerConfig(
        name="p2-k3", k=3, f_inputs=(0, 1, 3), g_inputs=(1, 2),
        gamma_g=((0.005, 0.003, 0.002), (0.002, 0.004, 0.001)),
        g_hat0=((2.0, 0.0, 0.5), (0.0, 6.0, 0.3))),
    "p2-inputs-FSTC": ControllerConfig(
        name="p2-in", reaching="super_twisting", fuzzy="t1", f_inputs=(0, 2), g_inputs=(1, 3),
        n_sets=5),
    "paper-options": ControllerConfig(name="options", leakage=0.2, theta_bound=40.0,
                                      u_max=25.0, dead_zone=0.02),
    "paper-nt": ControllerConfig(name="nt", type_reduction="nt"),
    "paper-bmm": ControllerConfig(name="bmm", type_reduction="bmm"),
    "paper-gauss-mean": ControllerConfig(name="gm", mf="gauss_mean"),
    "paper-triangular": ControllerConfig(name="tri", mf="triangular"),
    "FSTC-triangular": paper_config("FSTC").replace(name="tri1", mf="triangular", n_sets=4),
    "FSMC-gauss-mean": paper_config("FSMC").replace(name="gm1", mf="gauss_mean"),
    "paper-ekm": ControllerConfig(name="ekm", type_reduction="ekm"),
    "paper-eiasc": ControllerConfig(name="eiasc", type_reduction="eiasc"),
    "p2-k3-exhaustive": ControllerConfig(
        name="p2-k3-ex", k=3, f_inputs=(0, 1, 3), g_inputs=(1, 2), type_reduction="exhaustive",
        gamma_g=((0.005, 0.003, 0.002), (0.002, 0.004, 0.001)),
        g_hat0=((2.0, 0.0, 0.5), (0.0, 6.0, 0.3))),
    "p1-k1-triangular-bmm": config_from_dict({**_PENDULUM["controller"], "mf": "triangular",
                                              "type_reduction": "bmm", "n_sets": 5}),
    # the options beyond the paper (issue 13) and the presets built from them
    "paper-phi": ControllerConfig(name="phi", phi=(0.3, 0.0)),
    "FSTC-phi": paper_config("FSTC").replace(name="phi1", phi=(0.2, 0.5)),
    "paper-g-floor": ControllerConfig(name="gf", g_floor=1.5, g_hat0=((2.0, 0.4), (-0.3, -6.0))),
    "p2-k3-g-floor": ControllerConfig(
        name="p2-k3-gf", k=3, g_floor=0.8, gamma_g=((0.5, 0.3, 0.2), (0.2, 0.4, 0.1)),
        g_hat0=((2.0, 0.0, 0.5), (0.0, 6.0, 0.3))),
    "paper-lowpass": ControllerConfig(name="lp", velocity="lowpass", vel_tau=0.02),
    "paper-levant": ControllerConfig(name="lv", velocity="levant", diff_lipschitz=30.0),
    # the error low-pass (issue 22), alone and after the velocity low-pass
    "paper-err-lowpass": ControllerConfig(name="elp", err_tau=0.02),
    "FSTC-err-lowpass-lowpass": paper_config("FSTC").replace(name="elp1", err_tau=0.005,
                                                             velocity="lowpass"),
    "FSMC-levant": paper_config("FSMC").replace(name="lv1", velocity="levant"),
    # the gain systems started at FSTC's gains (issue 22), with leakage towards them and with
    # 5 triangular sets (centres -1, -0.5, 0, 0.5, 1), gamma_a = 0 keeping a_i = gain_a0_i
    "paper-gain0": ControllerConfig(name="g0", gain_a0=(2.0, 3.0), gain_b0=(6.0, 7.0),
                                    leakage=0.05, phi=(0.5, 0.5)),
    "p1-k1-gain0-triangular": config_from_dict({**_PENDULUM["controller"], "mf": "triangular",
                                                "n_sets": 5, "gamma_a": [0.0],
                                                "gain_a0": [2.0], "gain_b0": [6.0],
                                                "phi": [1.0]}),
    "p1-k1-lowpass-phi": config_from_dict({**_PENDULUM["controller"], "velocity": "lowpass",
                                           "phi": [0.4]}),
    "preset-smooth": paper_config("IT2-AFSTC-smooth"),
    "preset-smooth-noise": paper_config("IT2-AFSTC-smooth-noise"),
    "preset-robust-G": paper_config("IT2-AFSTC-robust-G"),
}


@pytest.fixture(scope="module")
def libs(tmp_path_factory):
    """One compiled library per shape (built on first use)."""
    cache = {}

    def get(name: str):
        if name not in cache:
            cache[name] = build_library(SHAPES[name], tmp_path_factory.mktemp(name))
        return cache[name]

    return get


def _rel(a, b, scale=None) -> float:
    """``max_i |a_i - b_i| / s_i`` with ``s_i = max(|b_i|, scale_i)`` when a term scale is
    given, else norm-wise ``max|a - b| / max|b|``."""
    a, b = np.atleast_1d(np.asarray(a, float)), np.atleast_1d(np.asarray(b, float))
    d = np.abs(a - b)
    if scale is None:
        top = np.max(np.abs(b)) if b.size else 0.0
        return 0.0 if not np.any(d) else float(np.max(d) / max(top, 1e-300))
    s = np.maximum(np.abs(b), np.broadcast_to(np.asarray(scale, float), b.shape))
    return 0.0 if not np.any(d) else float(np.max(d / np.maximum(s, 1e-300)))


def _term_scales(ctrl: Controller, xi: np.ndarray, x, ref) -> dict[str, np.ndarray]:
    """The magnitudes of the terms summed into each quantity (DESIGN.md section 6: the
    rounding of a sum is relative to its terms, so a sum that cancels is judged by them).

    y_r = sum theta_j xi_j: sum |theta_j xi_j|; u = G^+ rhs, rhs_i = x_d^(n)_i - F_i +
    delta_i - u_ST_i: sum_i |G^+_ji| (|x_d^(n)_i| + |F_i| + |delta_i| + |u_ST_i|); the rates
    -gamma factor xi with |u_j| replaced by its scale."""
    c, bank = ctrl.config, ctrl.bank
    p, k, n = c.p, c.k, c.n
    y_scale = bank.row_sums(np.abs(ctrl.theta * xi))
    err = [r - v for r, v in zip(ref, x)]
    delta = [sum(w * err[j] for w, j in terms) for terms in ctrl._delta_terms]
    y = ctrl._y
    s_adapt = ctrl._s if c.dead_zone == 0 else [0.0 if abs(v) < c.dead_zone else v
                                                for v in ctrl._s]
    u_st, fac_r = ctrl.reaching.evaluate(ctrl._s, ctrl._z, y[p + p * k:], s_adapt)
    rhs = np.abs(ref[n * p:]) + np.abs(y[:p]) + np.abs(delta) + np.abs(u_st)
    u_scale = np.abs(np.linalg.pinv(ctrl.g_hat, rcond=1e-6)) @ rhs
    factor = list(np.abs(s_adapt)) + [abs(si) * uj for si in s_adapt for uj in u_scale] + [
        abs(f) for f in fac_r]
    rate_scale = np.abs(bank.spread(ctrl._neg_gamma * np.array(factor)) * xi)
    return {"y": y_scale, "u": u_scale, "rate": rate_scale}


def _differences(nat: NativeController, ctrl: Controller, x, ref) -> dict[str, float]:
    o = nat.outputs()
    sc = _term_scales(ctrl, o["xi"], x, ref)
    p, pk = ctrl.p, ctrl.p * ctrl.k
    gains = np.asarray(ctrl.gains)
    ys = sc["y"]
    return {
        "u": _rel(o["u"], ctrl.u, sc["u"]), "s": _rel(o["s"], ctrl.s), "e": _rel(o["e"], ctrl.e),
        "F-hat": _rel(o["y"][:p], ctrl.f_hat, ys[:p]),
        "G-hat": _rel(o["y"][p:p + pk], ctrl.g_hat.ravel(), ys[p:p + pk]),
        "gains": _rel(np.r_[o["gain_a"], o["gain_b"]], np.r_[gains[:, 0], gains[:, 1]],
                      ys[p + pk:] if ys.size > p + pk else None),
        "sigma_min": _rel(o["sigma_min"], ctrl.sigma_min),
        "theta": _rel(o["theta"], ctrl.theta), "rate": _rel(o["rate"], ctrl._rate, sc["rate"]),
        "z": _rel(o["z"], ctrl.z), "clipped": float(o["clipped_count"] != ctrl.clipped_count),
        "sat(s/phi)": _rel(o["sign_s"], ctrl._sign_s),
        "velocity": _rel(np.r_[o["vel0"], o["vel1"], o["x_prev"]],
                         np.r_[ctrl._vel0, ctrl._vel1, ctrl._x_prev]),
        # plain norm-wise figures, reported (a sum that cancels inflates them)
        "u (plain)": _rel(o["u"], ctrl.u), "rate (plain)": _rel(o["rate"], ctrl._rate),
    }


def _random_state(ctrl: Controller, rng: np.random.Generator, t: float) -> None:
    """A random controller state (thetas around their start, pending rates, integrators)."""
    c = ctrl.config
    th = ctrl.bank.theta0.copy()
    sl_f, sl_g = ctrl.bank.system_slice("F"), ctrl.bank.system_slice("G")
    th[sl_f] += rng.normal(0.0, 20.0, sl_f.stop - sl_f.start)
    th[sl_g] += rng.normal(0.0, 0.2, sl_g.stop - sl_g.start)
    th[sl_g.stop:] += rng.normal(0.0, 3.0, th.size - sl_g.stop)
    if rng.random() < 0.1:  # ties: rules sharing one theta value
        th[sl_f] = np.round(th[sl_f] / 10.0) * 10.0
    ctrl.theta = th
    ctrl._rate = rng.normal(0.0, 5.0, th.size)
    ctrl._z = rng.normal(0.0, 0.5, c.p).tolist()
    ctrl._sign_s = rng.choice([-1.0, 0.0, 1.0], c.p).tolist()
    ctrl.t = t
    ctrl.bank._mask = None
    if c.velocity != "measured":  # the estimator's state (z0, z1 / filtered x', last x)
        r = np.asarray(c.state_radius)
        ctrl._vel0 = rng.uniform(-1.0, 1.0, c.p).tolist()
        ctrl._vel1 = (rng.uniform(-1.0, 1.0, c.p) * r[c.p:2 * c.p]).tolist()
        ctrl._x_prev = (np.asarray(ctrl._vel0) + rng.normal(0.0, 0.01, c.p)).tolist()


def _random_inputs(c: ControllerConfig, rng: np.random.Generator) -> tuple[list, list]:
    r = np.asarray(c.state_radius)
    x = rng.uniform(-1.3, 1.3, r.size) * r  # some outside the universes (clipped)
    ref = np.r_[x + rng.normal(0.0, 0.2, r.size), rng.normal(0.0, 1.0, c.p)]
    return x.tolist(), ref.tolist()


@pytest.mark.parametrize("shape", sorted(SHAPES))
def test_random_states_agree_per_step(libs, shape):
    cfg = SHAPES[shape]
    lib = libs(shape)
    rng = np.random.default_rng(sum(map(ord, shape)))
    ctrl = Controller(cfg)
    nat = NativeController(lib, cfg)
    worst: dict[str, float] = {}
    n_states, n_follow, h = 70, 3, 1e-3
    for i in range(n_states):
        t = 1.0 + i * 0.01
        _random_state(ctrl, rng, t)
        nat.copy_state_from(ctrl)
        for j in range(n_follow):  # first step cold, the others warm-started on each side
            x, ref = _random_inputs(cfg, rng)
            tj = t + (j + 1) * h
            u = ctrl.step_values(tj, x, ref)
            st, _, _ = nat.step(tj, x, ref)
            assert st == 0 and all(map(math.isfinite, u))
            for q, d in _differences(nat, ctrl, x, ref).items():
                worst[q] = max(worst.get(q, 0.0), d)
    print(shape, {q: f"{d:.1e}" for q, d in worst.items()})
    assert worst.pop("clipped") == 0.0
    worst.pop("u (plain)"), worst.pop("rate (plain)")
    assert max(worst.values()) <= TOL, worst


def _paper_run(name: str, lib, steps: int = 6000, probe_every: int = 10):
    """The numpy closed loop of the paper (printed plant) with a C probe every few steps, over
    the paper's first 6 s (the transient and the settling; the whole 20 s runs of both kinds
    are compared closed-loop by test_native_paper and the golden values)."""
    from fmu_plant.arm import ArmParams, ArmSimulator
    from fmu_plant.reference import SinusoidReference

    cfg = paper_config(name)
    ctrl = Controller(cfg)
    probe = NativeController(lib, cfg)
    sim = ArmSimulator(ArmParams(coriolis="paper"))
    ref = SinusoidReference()
    h = 1e-3
    ts, xs, rs, us = [], [], [], []
    worst: dict[str, float] = {}
    x = sim.x.tolist()
    for k in range(steps):
        t = k * h
        r = ref.values(t)
        probing = k % probe_every == 0
        if probing:
            probe.copy_state_from(ctrl)
        u = ctrl.step_values(t, x, r)
        if probing:
            assert probe.step(t, x, r)[0] == 0
            for q, d in _differences(probe, ctrl, x, r).items():
                worst[q] = max(worst.get(q, 0.0), d)
        ts.append(t)
        xs.append(x)
        rs.append(r)
        us.append(u)
        x = list(sim.advance_values(t, h, u))
    return cfg, np.array(ts), np.array(xs), np.array(rs), np.array(us), worst


@pytest.mark.parametrize("name", ["IT2-AFSTC", "FSTC", "FSMC"])
def test_paper_run_replayed_open_loop(libs, name):
    import ctypes

    lib = libs(f"paper-{name}")
    cfg, ts, xs, rs, us, worst = _paper_run(name, lib)
    nat = NativeController(lib, cfg)
    n = len(ts)
    u_c = (ctypes.c_double * (n * cfg.k))()
    status = (ctypes.c_int * n)()
    arr = [(ctypes.c_double * a.size)(*a.ravel().tolist()) for a in (ts, xs, rs)]
    bad = nat.lib.shim_replay(nat.buf, n, *arr, u_c, status)
    assert bad == 0
    du = np.abs(np.array(u_c[:]).reshape(n, cfg.k) - us)
    print(name, f"open loop: max |du| = {du.max():.2e} N.m; per step:",
          {q: f"{d:.1e}" for q, d in worst.items()})
    assert du.max() <= 1e-10
    assert worst.pop("clipped") == 0.0
    assert worst["u (plain)"] <= TOL
    assert max(worst.values()) <= TOL, worst


@pytest.mark.parametrize("name", ["IT2-AFSTC-smooth", "IT2-AFSTC-smooth-noise",
                                  "IT2-AFSTC-robust-G"])
def test_preset_closed_loop_equals_numpy(libs, name):
    """Each preset closes its own loop with the paper's arm, in C and in numpy, for 3 s: u
    agrees per step within 1e-12 of its size (each loop fed by its own controller)."""
    from fmu_plant.arm import ArmParams, ArmSimulator
    from fmu_plant.reference import SinusoidReference

    cfg = paper_config(name)
    shape = {"IT2-AFSTC-smooth": "preset-smooth", "IT2-AFSTC-smooth-noise":
             "preset-smooth-noise", "IT2-AFSTC-robust-G": "preset-robust-G"}[name]
    nat, ctrl = NativeController(libs(shape), cfg), Controller(cfg)
    arms = [ArmSimulator(ArmParams(coriolis="paper")) for _ in range(2)]
    ref, h = SinusoidReference(), 1e-3
    xs = [a.x.tolist() for a in arms]
    worst = 0.0
    for k in range(3000):
        t = k * h
        r = ref.values(t)
        u_np = ctrl.step_values(t, xs[0], r)
        assert nat.step(t, xs[1], r)[0] == 0
        u_c = nat.outputs()["u"].tolist()
        worst = max(worst, _rel(u_c, u_np))
        xs = [list(a.advance_values(t, h, u)) for a, u in zip(arms, (u_np, u_c))]
    print(name, f"closed loop 3 s: worst per-step relative |du| {worst:.1e}")
    assert worst <= TOL


def test_pinv_matches_numpy(libs):
    """The pseudo-inverse of the shapes in use: closed form (2 x 2), Jacobi SVD (p x k)."""
    import ctypes

    from fmu_controller.controllers import pinv_apply

    rng = np.random.default_rng(7)
    for shape in ("paper-IT2-AFSTC", "p2-k3-inputs-IT2", "n3-p1-k2-IT2", "p1-k1-IT2"):
        cfg = SHAPES[shape]
        nat = NativeController(libs(shape), cfg)
        p, k = cfg.p, cfg.k
        worst_u = worst_s = 0.0
        for i in range(300):
            g = rng.normal(0.0, 2.0, (p, k))
            if i % 3 == 0 and p == 2:  # near-singular: the SVD path of the 2 x 2 too
                g[1] = g[0] * (1.0 + 10.0 ** rng.uniform(-9, -5)) + 10.0 ** -rng.uniform(7, 9)
            if i == 1:
                g[:] = 0.0
            v = rng.normal(0.0, 3.0, p)
            u_ref, s_ref = pinv_apply(g, v)
            u = (ctypes.c_double * k)()
            smin = ctypes.c_double()
            nat.lib.shim_pinv((ctypes.c_double * g.size)(*g.ravel()),
                              (ctypes.c_double * p)(*v), u, ctypes.byref(smin))
            cond = np.linalg.cond(g) if np.any(g) else 1.0
            worst_u = max(worst_u, _rel(u[:], u_ref) / max(1.0, min(cond, 1e6) * 1e-3))
            worst_s = max(worst_s, abs(smin.value - s_ref) / max(np.abs(g).max(), 1e-300))
        assert worst_u <= 1e-10, (shape, worst_u)
        assert worst_s <= 1e-12, (shape, worst_s)


def test_failed_step_leaves_state(libs):
    """A non-finite input or a step back in time fails without touching the state."""
    cfg = SHAPES["paper-IT2-AFSTC"]
    nat = NativeController(libs("paper-IT2-AFSTC"), cfg)
    x, ref = [0.1, 0.2, 0.0, 0.0], [0.0, 1.0, 1.0, 0.0, 0.0, -1.0]
    assert nat.step(0.0, x, ref)[0] == 0
    assert nat.step(0.001, x, ref)[0] == 0
    before = nat.outputs()
    st, idx, val = nat.step(0.002, [0.1, math.nan, 0.0, 0.0], ref)
    assert (st, idx) == (2, 1) and math.isnan(val)
    st, idx, val = nat.step(0.002, x, ref[:5] + [math.inf])
    assert (st, idx) == (2, 4 + 5)
    st, idx, val = nat.step(0.0005, x, ref)
    assert (st, val) == (3, 0.001)
    after = nat.outputs()
    for q in ("theta", "rate", "u", "z", "s"):
        np.testing.assert_array_equal(after[q], before[q])
    assert after["t"] == 0.001 and after["steps"] == 2


def test_hold_option_returns_last_u(tmp_path):
    cfg = ControllerConfig(name="hold", on_invalid="hold")
    nat = NativeController(build_library(cfg, tmp_path), cfg)
    ctrl = Controller(cfg)
    x, ref = [0.1, 0.2, 0.0, 0.0], [0.0, 1.0, 1.0, 0.0, 0.0, -1.0]
    nat.step(0.0, x, ref)
    u = ctrl.step_values(0.0, x, ref)
    assert nat.step(0.001, [math.nan] * 4, ref)[0] == 1  # CTL_HELD
    assert ctrl.step_values(0.001, [math.nan] * 4, ref) == u
    np.testing.assert_allclose(nat.outputs()["u"], u, rtol=TOL)
    assert nat.outputs()["steps"] == 1


@pytest.mark.parametrize("change, field", [
    ({"n_sets": 9}, "n_sets"), ({"mf": "triangular", "n_sets": 1}, "n_sets"),
    ({"n": 3, "state_radius": (1.0,) * 6, "n_sets": 5}, "f_inputs"),  # 5^6 rules
])
def test_unsupported_structures_refused(change, field):
    cfg = paper_config("IT2-AFSTC").replace(**change)
    with pytest.raises(ValueError, match=field):
        check_supported(cfg)
    with pytest.raises(ValueError, match=field):
        render_controller_config(cfg)


def test_unknown_option_refused():
    """A ControllerConfig field the C code does not know is refused unless at its default."""
    import dataclasses

    @dataclasses.dataclass(frozen=True)
    class Extended(ControllerConfig):
        future_option: float = 0.0

    render_controller_config(Extended())
    with pytest.raises(ValueError, match="future_option: the native controllers do not "
                                         "implement"):
        check_supported(Extended(future_option=0.1))


def test_options_beyond_the_paper_are_accepted():
    """Every option of the numpy controllers is native (run-time values, not structure)."""
    base = paper_config("IT2-AFSTC")
    for field, value in (("phi", (1.0, 1.0)), ("g_floor", 0.5), ("velocity", "lowpass"),
                         ("velocity", "levant"), ("vel_tau", 0.5), ("diff_lipschitz", 3.0),
                         ("err_tau", 0.02), ("leakage", 0.2)):
        check_supported(base.replace(**{field: value}))
        assert render_controller_config(base.replace(**{field: value})) == \
            render_controller_config(base).replace(repr(base.name), repr(base.name))


def test_type1_ignores_type_reduction():
    text = render_controller_config(paper_config("FSTC").replace(type_reduction="ekm"))
    assert "#define CTL_IT2 0" in text


# --- the model file at the model.h level ---------------------------------------------------

MODEL_OK, MODEL_DISCARD, MODEL_ERROR = 0, 2, 3


@pytest.fixture(scope="module")
def model_libs(tmp_path_factory):
    cache = {}

    def get(name: str, toml=None):
        if name not in cache:
            cache[name] = build_model_library(name, tmp_path_factory.mktemp("m" + name), toml)
        return cache[name]

    return get


ARM_X = ["q[1]", "q[2]", "dq[1]", "dq[2]"]
ARM_REF = ["q_ref[1]", "q_ref[2]", "dq_ref[1]", "dq_ref[2]", "ddq_ref[1]", "ddq_ref[2]"]


def _set_inputs(m: NativeModel, names, values) -> None:
    for nm, v in zip(names, values):
        m.set(nm, v)


@pytest.mark.parametrize("name, paper", [("IT2AFSTC", "IT2-AFSTC"), ("FSTC", "FSTC"),
                                         ("FSMC", "FSMC")])
def test_model_steps_as_the_controller(model_libs, name, paper):
    """controller_model.c publishes what the Python slave publishes (ControllerSlave._step)."""
    m = NativeModel(*model_libs(name))
    assert m.initialize() == (MODEL_OK, "")
    ctrl = Controller(paper_config(paper))
    rng = np.random.default_rng(3)
    for k in range(200):
        t = k * 1e-3
        x = (np.array([1.2, 0.4, 0.0, 0.0]) + rng.normal(0, 0.3, 4)).tolist()
        r = [math.sin(t), math.cos(t), math.cos(t), -math.sin(t), -math.sin(t), -math.cos(t)]
        _set_inputs(m, ARM_X + ARM_REF, x + r)
        assert m.do_step(t, 1e-3) == (MODEL_OK, "")
        u = ctrl.step_values(t, x, r)
        s, e, gains, smin = ctrl.output_values()
        got = [m.get(f"u[{j}]") for j in (1, 2)]
        assert _rel(got, u) <= TOL
        assert _rel([m.get("s[1]"), m.get("s[2]")], s) <= TOL
        assert _rel([m.get("e[1]"), m.get("e[2]")], e) <= TOL
        assert _rel([m.get("gain_a[1]"), m.get("gain_a[2]"), m.get("gain_b[1]"),
                     m.get("gain_b[2]")], [gains[0][0], gains[1][0], gains[0][1],
                                           gains[1][1]]) <= TOL
        assert _rel(m.get("sigma_min_G"), smin) <= TOL
        assert m.get("clipped_count") == ctrl.clipped_count


def test_model_non_finite_input_discards(model_libs):
    m = NativeModel(*model_libs("IT2AFSTC"))
    ref = NativeModel(*model_libs("IT2AFSTC"))
    for mm in (m, ref):
        assert mm.initialize()[0] == MODEL_OK
    x, r = [0.5, 0.1, 0.0, 0.0], [0.0, 1.0, 1.0, 0.0, 0.0, -1.0]
    for mm in (m, ref):
        _set_inputs(mm, ARM_X + ARM_REF, x + r)
        assert mm.do_step(0.0, 1e-3)[0] == MODEL_OK
    u_before = m.get("u[1]")
    m.set("dq[2]", math.nan)
    st, msg = m.do_step(1e-3, 1e-3)
    assert st == MODEL_DISCARD
    assert "dq[2] = nan" in msg and "not finite" in msg and "t = 0.001" in msg
    assert m.get("u[1]") == u_before  # outputs untouched
    m.set("ddq_ref[1]", -math.inf)
    m.set("dq[2]", 0.0)
    st, msg = m.do_step(1e-3, 1e-3)
    assert st == MODEL_DISCARD and "ddq_ref[1] = -inf" in msg
    # the learned parameters are untouched: the next good step equals an undisturbed one
    m.set("ddq_ref[1]", 0.0)
    for mm in (m, ref):
        assert mm.do_step(1e-3, 1e-3)[0] == MODEL_OK
    assert m.get("u[1]") == ref.get("u[1]") and m.get("u[2]") == ref.get("u[2]")
    st, msg = m.do_step(0.0, 1e-3)
    assert st == MODEL_DISCARD and "t: expected t >= 0.001" in msg


@pytest.mark.parametrize("name, var, value, text", [
    ("IT2AFSTC", "lambda[1]", -1.0, "lambda[1] = -1.0 is out of range: must be finite and > 0"),
    ("IT2AFSTC", "gamma_f[1]", -1.0, "gamma_f[1] = -1.0 is out of range: must be finite and "
                                     ">= 0"),
    ("IT2AFSTC", "gamma_g[1,2]", math.nan, "gamma_g[1,2] = nan is out of range"),
    ("IT2AFSTC", "gamma_b[2]", -5.0, "gamma_b[2] = -5.0"),
    ("IT2AFSTC", "gamma_a[1]", -1.0, "gamma_a[1] = -1.0 is out of range: must be finite and "
                                      ">= 0"),
    ("IT2AFSTC", "phi[2]", -0.1, "phi[2] = -0.1 is out of range: must be finite and >= 0"),
    ("IT2AFSTC", "g_floor", math.nan, "g_floor = nan is out of range"),
    ("IT2AFSTC", "vel_tau", 0.0, "vel_tau = 0.0 is out of range: must be finite and > 0"),
    ("FSMC", "diff_lipschitz", -2.0, "diff_lipschitz = -2.0 is out of range"),
    ("FSTC", "err_tau", -0.01, "err_tau = -0.01 is out of range: must be finite and >= 0"),
    ("FSMC", "leakage", math.nan, "leakage = nan is out of range: must be finite and >= 0"),
    ("IT2AFSTC", "G_hat0[2,1]", math.inf, "G_hat0[2,1] = inf is not finite"),
    ("IT2AFSTC", "q_range", 0.0, "q_range = 0.0 is out of range"),
    ("IT2AFSTC", "s_range", -1e-3, "s_range = -0.001 is out of range"),
    ("FSTC", "alpha[1]", -2.0, "alpha[1] = -2.0 is out of range: must be finite and >= 0"),
    ("FSTC", "beta[2]", math.inf, "beta[2] = inf"),
    ("FSMC", "mu[2]", -0.5, "mu[2] = -0.5 is out of range: must be finite and >= 0"),
    ("FSMC", "dq_range", math.nan, "dq_range = nan"),
])
def test_model_bad_parameter_is_an_error(model_libs, name, var, value, text):
    m = NativeModel(*model_libs(name))
    m.set(var, value)
    st, msg = m.initialize()
    assert st == MODEL_ERROR
    assert text in msg and "initialization failed: parameter" in msg


def test_model_parameter_checks_in_the_python_slaves_order(model_libs):
    """The slave's own ranges in its order (a negative rate and a bad range: the rate is
    reported, as ControllerSlave._config_from_parameters does); a zero rate is no error."""
    m = NativeModel(*model_libs("IT2AFSTC"))
    m.set("gamma_f[1]", -1.0)
    m.set("dq_range", -2.0)
    st, msg = m.initialize()
    assert st == MODEL_ERROR and "gamma_f[1] = -1.0" in msg and "dq_range" not in msg


def test_model_bad_parameters_match_python_slave_ranges(model_libs):
    """Edge values the Python slave accepts are accepted (alpha = 0, mu = 0, G_hat0 < 0, zero
    learning rates: "do not adapt")."""
    m = NativeModel(*model_libs("IT2AFSTC"))
    zero = ("gamma_f[2]", "gamma_g[1,2]", "gamma_g[2,1]", "gamma_a[1]", "gamma_b[2]")
    for var in zero:
        m.set(var, 0.0)
    assert m.initialize() == (MODEL_OK, "")
    c = paper_config("IT2-AFSTC")
    ctrl = Controller(c.replace(gamma_f=(c.gamma_f[0], 0.0), gamma_a=(0.0, c.gamma_a[1]),
                                gamma_b=(c.gamma_b[0], 0.0),
                                gamma_g=((c.gamma_g[0][0], 0.0), (0.0, c.gamma_g[1][1]))))
    for k in range(100):  # and it steps as the numpy controller with the same zero rates
        t = k * 1e-3
        x = [1.2, 0.4, 0.0, 0.0]
        r = [math.sin(t), math.cos(t), math.cos(t), -math.sin(t), -math.sin(t), -math.cos(t)]
        _set_inputs(m, ARM_X + ARM_REF, x + r)
        assert m.do_step(t, 1e-3) == (MODEL_OK, "")
        assert _rel([m.get("u[1]"), m.get("u[2]")], ctrl.step_values(t, x, r)) <= TOL
    m = NativeModel(*model_libs("FSTC"))
    m.set("alpha[1]", 0.0)
    m.set("beta[2]", 0.0)
    m.set("G_hat0[1,2]", -3.0)
    assert m.initialize() == (MODEL_OK, "")
    m = NativeModel(*model_libs("FSMC"))
    m.set("mu[1]", 0.0)
    assert m.initialize() == (MODEL_OK, "")
    m = NativeModel(*model_libs("IT2AFSTC"))
    m.set("gamma_a[2]", 0.0)  # no integral term (IT2AFSTCsmoothnoise)
    assert m.initialize() == (MODEL_OK, "")


def test_model_options_checked_as_the_python_slave(model_libs):
    """velocity is an FMI String among config.VELOCITY_SOURCES; g_floor needs a non-zero
    diagonal of G_hat0; a changed inert parameter is logged (status OK)."""
    m = NativeModel(*model_libs("IT2AFSTC"))
    m.set("velocity", "bogus")
    st, msg = m.initialize()
    assert st == MODEL_ERROR and "parameter velocity = 'bogus' is out of range: must be one " \
        "of ['measured', 'levant', 'lowpass']" in msg
    m = NativeModel(*model_libs("IT2AFSTC"))
    m.set("g_floor", 0.5)
    m.set("G_hat0[2,2]", 0.0)
    st, msg = m.initialize()
    assert st == MODEL_ERROR and "g_floor" in msg and "G_hat0[2,2]" in msg
    m = NativeModel(*model_libs("IT2AFSTC"))
    m.set("vel_tau", 0.5)  # velocity = measured: no effect
    st, msg = m.initialize()
    assert st == MODEL_OK and "parameter vel_tau = 0.5 has no effect" in msg
    m.set("velocity", "lowpass")
    assert m.initialize() == (MODEL_OK, "")


@pytest.mark.parametrize("name, paper", [("IT2AFSTCsmooth", "IT2-AFSTC-smooth"),
                                         ("IT2AFSTCsmoothnoise", "IT2-AFSTC-smooth-noise"),
                                         ("IT2AFSTCrobustG", "IT2-AFSTC-robust-G")])
def test_model_presets_and_run_time_options_step_as_the_controller(model_libs, name, paper):
    """The presets' model files at their defaults, and with options set at run time (as a
    host sets FMI parameters), publish what the numpy controller of that configuration does."""
    for changes, cfg_changes in (({}, {}), ({"velocity": "levant", "diff_lipschitz": 20.0,
                                             "phi[1]": 0.2, "g_floor": 1.0},
                                            {"velocity": "levant", "diff_lipschitz": 20.0,
                                             "phi": None, "g_floor": 1.0})):
        m = NativeModel(*model_libs(name))
        for var, value in changes.items():
            m.set(var, value)
        assert m.initialize()[0] == MODEL_OK
        cfg = paper_config(paper)
        if cfg_changes:
            cfg = cfg.replace(**{**cfg_changes, "phi": (0.2, cfg.phi_values[1])})
        ctrl = Controller(cfg)
        rng = np.random.default_rng(5)
        for k in range(100):
            t = k * 1e-3
            x = (np.array([1.2, 0.4, 0.0, 0.0]) + rng.normal(0, 0.3, 4)).tolist()
            r = [math.sin(t), math.cos(t), math.cos(t), -math.sin(t), -math.sin(t),
                 -math.cos(t)]
            _set_inputs(m, ARM_X + ARM_REF, x + r)
            assert m.do_step(t, 1e-3) == (MODEL_OK, "")
            u = ctrl.step_values(t, x, r)
            assert _rel([m.get("u[1]"), m.get("u[2]")], u) <= TOL, (name, changes, k)


def test_model_generic_interface(model_libs):
    """A TOML controller (pendulum, p = k = 1) with its own variable names and ranges."""
    m = NativeModel(*model_libs("PendulumIT2AFSTC", _PENDULUM))
    assert m.initialize() == (MODEL_OK, "")
    ctrl = Controller(config_from_dict(_PENDULUM["controller"]))
    for k in range(50):
        t = k * 1e-3
        x, r = [0.3 - 0.001 * k, 0.1], [math.sin(t), math.cos(t), -math.sin(t)]
        _set_inputs(m, ["theta", "dtheta", "theta_ref", "dtheta_ref", "ddtheta_ref"], x + r)
        assert m.do_step(t, 1e-3) == (MODEL_OK, "")
        u = ctrl.step_values(t, x, r)
        assert _rel(m.get("tau"), u) <= TOL
    m.set("state_range[2]", -1.0)
    st, msg = m.initialize()
    assert st == MODEL_ERROR and "state_range[2] = -1.0" in msg


_PENDULUM_OPTIONS = {**_PENDULUM, "controller": {**_PENDULUM["controller"], "phi": [0.3],
                                                  "g_floor": 1.0, "velocity": "lowpass",
                                                  "vel_tau": 0.02}}


def test_model_generic_interface_with_options(model_libs):
    """A TOML controller with every option (phi, g_floor, velocity = "lowpass", vel_tau):
    the model file steps as the numpy controller of that TOML, and a run-time change to
    Levant too."""
    for velocity in ("lowpass", "levant"):
        m = NativeModel(*model_libs("PendulumOptions", _PENDULUM_OPTIONS))
        m.set("velocity", velocity)
        assert m.initialize()[0] == MODEL_OK
        ctrl = Controller(config_from_dict({**_PENDULUM_OPTIONS["controller"],
                                            "velocity": velocity}))
        for k in range(100):
            t = k * 1e-3
            x, r = [0.3 - 0.001 * k, 0.1 + 0.01 * math.sin(50 * t)], [math.sin(t),
                                                                      math.cos(t), -math.sin(t)]
            _set_inputs(m, ["theta", "dtheta", "theta_ref", "dtheta_ref", "ddtheta_ref"], x + r)
            assert m.do_step(t, 1e-3) == (MODEL_OK, "")
            assert _rel(m.get("tau"), ctrl.step_values(t, x, r)) <= TOL, (velocity, k)


def test_native_config_build_with_options(tmp_path):
    """``build_fmus.py --native --config`` of a TOML with options builds (FMI 2.0 and 3.0)
    and the FMUs pass fmpy's validation with the options as parameters."""
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    text = (ROOT / "examples" / "pendulum_it2afstc.toml").read_text()
    text = text.replace("[controller]\n", "[controller]\nphi = [0.3]\ng_floor = 1.0\n"
                        "velocity = \"lowpass\"\nvel_tau = 0.02\n", 1)
    assert tomllib.loads(text) == _PENDULUM_OPTIONS
    toml = tmp_path / "opts.toml"
    toml.write_text(text)
    proc = subprocess.run([sys.executable, str(ROOT / "build_fmus.py"), "--native", "--config",
                           str(toml), "--name", "PendOpts", "--no-reference", "--fmi", "2,3",
                           "--platforms", "linux64", "--out", str(tmp_path / "out")],
                          cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    for sub in ("native", "native-fmi3"):
        path = tmp_path / "out" / sub / "PendOpts.fmu"
        assert validate_fmu(str(path)) == []
        starts = {v.name: v.start for v in read_model_description(str(path)).modelVariables}
        assert starts["velocity"] == "lowpass" and float(starts["g_floor"]) == 1.0
        assert float(starts["phi[1]"]) == 0.3 and float(starts["vel_tau"]) == 0.02


@pytest.mark.parametrize("cc", ["gcc", "x86_64-w64-mingw32-gcc"])
def test_sources_compile_clean(tmp_path, cc):
    """C99, -Wall -Wextra -pedantic clean (as errors) with gcc and mingw-w64, every source of
    the controller FMUs (the three paper ones and a TOML one)."""
    if shutil.which(cc) is None:
        pytest.fail(f"{cc} is not installed: install Debian's gcc-mingw-w64-x86-64 (.ci/run "
                    "does)")
    from fmu_controller.native_config import C_SOURCES

    for name, toml in (("IT2AFSTC", None), ("FSTC", None), ("FSMC", None),
                       ("PendulumIT2AFSTC", _PENDULUM)):
        folder = tmp_path / name
        write_model_headers(name, folder, toml)
        cmd = [cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-Werror",
               "-ffp-contract=off", f"-I{folder}", f"-I{C_DIR}",
               f"-I{ROOT / 'fmu_export' / 'c'}", "-c", *(str(C_DIR / s) for s in C_SOURCES)]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=folder)
        assert proc.returncode == 0, (name, proc.stderr)
        assert all((folder / s.replace(".c", ".o")).is_file() for s in C_SOURCES)


def test_math_sources_compile_clean_with_mingw(tmp_path):
    """The variants gcc builds above (-Werror) compile -pedantic clean with mingw-w64 too (one
    shape per kind of code path: type reductions, rule counts, memberships, the options)."""
    cc = "x86_64-w64-mingw32-gcc"
    if shutil.which(cc) is None:
        pytest.fail(f"{cc} is not installed: install Debian's gcc-mingw-w64-x86-64 (.ci/run "
                    "does)")
    from fmu_controller.native_config import C_SOURCES

    for shape in ("paper-eiasc", "p2-k3-exhaustive", "paper-gauss-mean", "p1-k1-FSMC",
                  "paper-options"):
        folder = tmp_path / shape
        folder.mkdir()
        (folder / "controller_config.h").write_text(render_controller_config(SHAPES[shape]))
        cmd = [cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-Werror",
               f"-I{folder}", f"-I{C_DIR}", "-c",
               *(str(C_DIR / s) for s in C_SOURCES if s != "controller_model.c")]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=folder)
        assert proc.returncode == 0, (shape, proc.stderr)

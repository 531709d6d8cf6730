"""Universes with centres, k defaulting to p, the generic reference, and a third-order system
(controller + its reference from ``build_fmus.py --config`` + a user-written plant FMU) run end
to end, equal to the same loop in-process bit for bit."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmus.build_test_fmus import build_all

from cosim.engine.master import Master
from cosim.engine.ssp import Connection, System
from fmu_controller.config import config_from_dict, paper_config
from fmu_controller.controllers import make_controller
from fmu_export.build import load_toml
from fmu_plant.reference import SignalReference, SinusoidReference

ROOT = Path(__file__).resolve().parents[1]
TOML = ROOT / "examples" / "third_order_it2afstc.toml"


def _drive(ctrl, n=200):
    ref = SinusoidReference()
    out = []
    for k in range(n):
        t = k * 1e-3
        x = [1.2 * math.cos(t), 0.4 + 0.3 * math.sin(2 * t), -1.2 * math.sin(t), 0.6 * t]
        out.append(list(ctrl.step(t, x, ref.evaluate(t))) + [ctrl.clipped_count])
    return np.array(out)


def test_zero_centres_are_todays_universes_bit_for_bit():
    base = paper_config("IT2-AFSTC")
    zero = base.replace(state_centre=(0.0,) * 4, s_centre=(0.0, 0.0))
    assert np.array_equal(_drive(make_controller(base)), _drive(make_controller(zero)))


def test_centred_universe_moves_the_clipping():
    base = paper_config("FSTC")
    c = make_controller(base)
    r = base.state_radius[0]
    far = [0.0, 0.0, 0.0, 0.0]
    c.step(0.0, [-1.9 * r + 0.1, 0.0, 0.0, 0.0], far + [0.0, 0.0])
    assert c.clipped_count > 0  # outside [-r, r]
    centred = make_controller(base.replace(state_centre=(-r, 0.0, 0.0, 0.0)))
    centred.step(0.0, [-1.9 * r + 0.1, 0.0, 0.0, 0.0], far + [0.0, 0.0])
    assert centred.clipped_count == 0  # inside [-2 r, 0]


def test_lo_hi_universes_equal_centre_and_radius():
    d = paper_config("IT2-AFSTC").to_dict()
    d.pop("state_radius")
    a = config_from_dict({**d, "state_universe": [[-1.0, 0.5], [-1.5, 1.5], [-2, 2], [-2, 2]]})
    assert a.state_centre == (-0.25, 0.0, 0.0, 0.0) and a.state_radius == (0.75, 1.5, 2, 2)
    with pytest.raises(ValueError, match="state_universe"):
        config_from_dict({**d, "state_universe": [[1.0, -1.0]] * 4})
    with pytest.raises(ValueError, match="state_centre: expected 4 values"):
        paper_config("FSTC").replace(state_centre=(0.0,))


def test_k_defaults_to_p_and_the_cause_is_named():
    d = load_toml(TOML)["controller"]
    assert "k" not in d and config_from_dict(d).k == 1
    bad = dict(d, gamma_g=[[0.001, 0.002]])
    with pytest.raises(ValueError, match=r"gamma_g: expected a 1 x 1 matrix.*k was not given: "
                                         r"it defaults to p = 1"):
        config_from_dict(bad)


def test_signal_reference_derivatives_and_paper_special_case():
    r = SignalReference(2, 3, offset=[0.1, -0.3], amplitude=[[1.0, 0.5], [0.2, 0.0]],
                        omega=[[1.0, 3.0], [2.0, 1.0]], phase=[[0.0, 0.3], [0.1, 0.0]],
                        step_height=[[0.5], [-0.2]], step_time=[[1.0], [0.5]],
                        step_rise=[[0.2], [0.1]])
    for t in (0.3, 0.95, 1.6):  # central differences of each order against the next
        e = 1e-6
        d = (np.array(r.values(t + e)) - np.array(r.values(t - e))) / (2 * e)
        np.testing.assert_allclose(d[:6], r.values(t)[2:8], rtol=0, atol=5e-8)
    assert r.values(50.0)[0] == pytest.approx(0.1 + math.sin(50) + 0.5 * math.sin(150.3) + 0.5)
    paper = SignalReference(2, 2, amplitude=[[1.0], [1.0]], omega=[[1.0], [1.0]],
                            phase=[[0.0], [math.pi / 2]])
    for t in (0.0, 0.7, 13.1):
        assert paper.values(t) == SinusoidReference().values(t)
    with pytest.raises(ValueError, match="step_rise"):
        SignalReference(1, 1, step_height=[[1.0]], step_time=[[0.0]], step_rise=[[0.0]])


@pytest.fixture(scope="module")
def third_order(tmp_path_factory):
    out = tmp_path_factory.mktemp("order3")
    proc = subprocess.run([sys.executable, str(ROOT / "build_fmus.py"), "--config", str(TOML),
                           "--out", str(out)], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    plant = build_all(tmp_path_factory.getbasetemp() / "master_test_fmus")["UserPlant"]
    return out / "ThirdOrderIT2AFSTC.fmu", out / "ThirdOrderIT2AFSTCReference.fmu", plant


def _plant_step(s, u, h, a0=1.0, a1=3.0, a2=3.0, b=1.0):
    """tests/fmus/cosim_test_user_plant.py's RK4, operation for operation."""
    def f(s):
        x, dx, ddx = s
        return (dx, ddx, b * u - a0 * x - a1 * dx - a2 * ddx)
    hh = h / 10
    for _ in range(10):
        k1 = f(s)
        k2 = f([a + hh / 2 * q for a, q in zip(s, k1)])
        k3 = f([a + hh / 2 * q for a, q in zip(s, k2)])
        k4 = f([a + hh * q for a, q in zip(s, k3)])
        s = [a + hh / 6 * (p + 2 * q + 2 * r + w) for a, p, q, r, w in zip(s, k1, k2, k3, k4)]
    return s


def test_third_order_system_end_to_end(third_order):
    ctrl_fmu, ref_fmu, plant_fmu = third_order
    cons = [Connection("Plant", a, "Controller", b)
            for a, b in (("x", "x[1]"), ("dx", "dx[1]"), ("ddx", "ddx[1]"))]
    cons += [Connection("Reference", v, "Controller", v)
             for v in ("x_ref[1]", "dx_ref[1]", "ddx_ref[1]", "dddx_ref[1]")]
    cons.append(Connection("Controller", "u[1]", "Plant", "u"))
    system = System(name="order3", connections=cons, parameters={"Plant.x0": -0.3},
                    components={"Plant": plant_fmu, "Controller": ctrl_fmu,
                                "Reference": ref_fmu})
    m = Master(system, step=1e-3)
    assert m.order[0] == "Controller" and m.delayed_connections() == []
    T, h = 2.0, 1e-3
    res = m.run(stop_time=T)
    assert res.ok, res.error
    d = res.data
    # the same loop in-process: controller, SignalReference and the plant's RK4
    cfg = load_toml(TOML)
    ctrl = make_controller(config_from_dict(cfg["controller"]))
    assert ctrl.config.state_centre == pytest.approx((-0.3, 0.0, 0.0))
    ref = SignalReference(1, 3, **cfg["reference"])
    s, us, xs = [-0.3, 0.0, 0.0], [], []
    for k in range(round(T / h)):
        t = k * h
        u = ctrl.step(t, s, ref.values(t))
        us.append(float(u[0]))
        s = _plant_step(s, float(u[0]), h)
        xs.append(s[0])
    assert np.array_equal(d["Controller.u[1]"][1:], us)
    assert np.array_equal(d["Plant.x"][1:], xs)
    assert np.array_equal(d["Reference.dddx_ref[1]"],
                          [ref.values(k * h)[3] for k in range(len(d))])
    e = np.abs(d["Controller.e[1]"])
    assert e.max() < 0.1  # tracks the step of 0.1 at t = 1 s and the sinusoid, bounded


def test_validate_warns_about_missing_units_and_passes(third_order, capsys):
    from cosim.cli import main

    ctrl_fmu, ref_fmu, _ = third_order  # the TOML gives no units (optional)
    assert main(["validate", str(ctrl_fmu), str(ref_fmu)]) == 0
    out = capsys.readouterr().out
    assert "OK (" in out and "warning: x[1]: Real input without a unit" in out

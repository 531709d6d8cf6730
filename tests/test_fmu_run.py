"""FMUs under fmpy and libcosimpy (each scenario in a subprocess): closed loop, state, bad input,
independence of instances, instantiate/free leak."""

from __future__ import annotations

import math

import pytest
from _fmu_support import EXAMPLE_TOML, GENERIC_NAME, built_fmus, run_scenario
from _native_support import native_fmus

pytestmark = pytest.mark.fmu


def test_closed_loop_fmpy_equals_in_process():
    r = run_scenario("closed_loop", "IT2AFSTC", "IT2-AFSTC", "2000")
    assert r["rows"] == 2000 and r["finite"], r
    assert r["reference"] == "cosim.study.inprocess.run_closed_loop", r
    assert r["max_diff"] == 0.0, r  # README: the FMUs equal the in-process loop bit for bit


@pytest.mark.parametrize("name", ["FSTC", "FSMC"])
def test_baseline_closed_loops_equal_in_process(name):
    r = run_scenario("closed_loop", name, name, "500")
    assert r["rows"] == 500 and r["max_diff"] == 0.0, r


def test_libcosim_jacobi_equals_fmpy_jacobi():
    r = run_scenario("libcosim", "IT2AFSTC", "2000")
    assert r["ok"] and r["rows"] == 2000, r
    assert r["max_diff"] == 0.0, r  # README: equals a plain fmpy Jacobi loop exactly (0.0)
    # the Jacobi delay of one sample on u: the arm states (q, dq) of the two schemes differ by
    # up to 0.496 (dq[2], rad/s) in the first 2 s; pinned +-10 %
    assert 0.45 < r["jacobi_vs_gauss_seidel_x"] < 0.55, r


@pytest.mark.parametrize("fmus", ["pythonfmu", "native"])
@pytest.mark.parametrize("name,kind", [("IT2AFSTC", "controller"), ("FSTC", "controller"),
                                       ("FSMC", "controller"), ("TwoLinkArm", "plant"),
                                       ("Reference", "reference"),
                                       ("IT2AFSTCsmooth", "controller"),
                                       ("IT2AFSTCsmoothnoise", "controller")])
def test_fmu_state_save_restore_serialize_reset(name, kind, fmus):
    """Both kinds: a state restores, serializes and deserializes bit for bit, also that of a
    preset with a boundary layer taken while s is inside it (the native FMU once refused its
    own state there: it checked z's integrand to be sign(s))."""
    layer = ("phi[1]=20", "phi[2]=20") if "smooth" in name else ()  # s well inside
    r = run_scenario("state", name, kind, *layer,
                     fmu_dir=built_fmus() if fmus == "pythonfmu" else native_fmus() / "native")
    for key in ("restore_equal", "restore_again_equal", "deserialized_equal",
                "reset_equal_fresh", "reset_equal_first", "before_init_state_equal", "changed"):
        assert r[key] is True, (key, r)
    if "smooth" in name:
        assert any(v is not None and 0 < abs(v) < 1 for v in r["s_over_phi"]), r["s_over_phi"]


def test_bad_inputs_discard_latch_and_log():
    r = run_scenario("bad")
    nan = r["nan_q1"]
    assert nan["statuses"] == [0, 0, 0, 0, 2, 2, 2]  # initialization, then 6 steps
    assert "input q[1] = nan is not finite" in nan["messages"][0]
    assert all(s == 2 for s in nan["log_status"])  # logged with status fmi2Discard
    assert "refused" in nan["messages"][1] and "q[1] = nan" in nan["messages"][1]
    assert all(math.isfinite(u) for u in nan["u"])  # outputs keep their last good values
    inf = r["inf_dqref2"]
    assert inf["statuses"][4:] == [2, 2, 2] and "dq_ref[2] = inf" in inf["messages"][0]
    # a refused parameter: exitInitializationMode is fmi2Error (logged as an error), every
    # step then fmi2Error too (only reset or free accepted), as in the native FMUs
    neg = r["neg_gamma"]
    assert neg["statuses"] == [3] * 7
    assert "gamma_f[1] = -1.0 is out of range" in neg["messages"][0]
    lam = r["zero_lambda"]
    assert lam["statuses"] == [3] * 7 and "lambda[2] = 0.0 is out of range" in lam["messages"][0]
    assert "q_range = -0.5" in r["neg_range"]["messages"][0]
    huge = r["huge_q"]  # a failing computation inside the controller
    assert huge["statuses"] == [0, 0, 0, 0, 2, 2, 2] and "not finite" in huge["messages"][0]
    arm = r["arm_nan_u"]
    assert arm["statuses"] == [0, 2, 2, 2] and "input u[1] = nan" in arm["messages"][0]
    m1 = r["arm_neg_m1"]
    assert m1["statuses"] == [3, 3, 3] and "m1 must be > 0" in m1["messages"][0]
    # a wrong-typed set is the host's error: fmi2Error logged with status error, the instance
    # healthy (its next step is fmi2OK)
    assert r["wrong_type"]["statuses"] == [3, 0]
    assert r["wrong_type"]["messages"] == [
        "fmi2SetInteger (IT2AFSTC.set_integer) failed: value reference 0 is not an Integer "
        "variable (it is q[1], a Real); nothing was read or written"]
    assert r["wrong_type"]["log_status"] == [3]
    # with logging off the message still reaches stderr
    assert r["quiet"]["statuses"] == [3, 3]
    assert "gamma_g[1,2] = -3.0 is out of range" in r["stderr"]
    assert r["returncode"] == 0


def test_instances_are_independent():
    r = run_scenario("multi")
    assert r["a_equal"] and r["b_equal"] and r["f_equal"] and r["m_equal"], r
    assert r["a_differs_from_b"], r
    assert len([p for p in r["packages"] if not p.endswith("_slave")]) == 3, r


def test_generic_toml_controller_fmu_equals_in_process():
    r = run_scenario("generic", GENERIC_NAME, str(EXAMPLE_TOML), "1000")
    assert r["max_diff"] == 0.0, r
    assert r["final_error"] < 0.05, r  # it tracks


def test_instantiate_free_leak_is_bounded():
    r = run_scenario("leak", "IT2AFSTC", "250")
    print(f"RSS growth over {r['cycles']} instantiate/free cycles: {r['growth_kb']:.0f} kB "
          f"({r['per_cycle_kb']:.1f} kB per cycle)")
    # generous: with pythonfmu's own export library RSS grew 8.2 kB per cycle over 500 cycles
    # (linearly); with the project's 4.8 kB, levelling off (1.2 kB per cycle over 2000)
    assert r["per_cycle_kb"] < 64.0, r
    assert r["sys_path_len"] < 50, r  # the resources folder is on sys.path once

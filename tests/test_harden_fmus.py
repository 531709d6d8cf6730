"""Bad FMI calls on the project's FMUs: each gets a status and a logged message, and a
refused call never breaks a healthy instance (pythonfmu 0.7.0 can return only fmi2OK,
fmi2Discard from doStep, or fmi2Fatal, which also frees the Python instance: a refused call
is therefore fmi2OK/fmi2Discard with a message logged at status fmi2Error)."""

from __future__ import annotations

import pytest
from _fmu_support import run_scenario


@pytest.fixture(scope="module")
def r():
    return run_scenario("harden")


def test_getter_of_another_type_is_refused_and_the_instance_stays_healthy(r):
    g = r["getter"]
    for label in ("int_of_real", "bool_of_real", "real_of_int", "unknown_vr"):
        case = g["cases"][label]
        assert case["status"] == 0, label
        assert case["log_status"] == [3], label  # logged with status fmi2Error
        assert "is not a" in case["messages"][0] and "ignored" in case["messages"][0]
    assert "(u[1], a Real)" in g["cases"]["int_of_real"]["messages"][0]
    assert g["steps_after"] == [0, 0, 0]
    assert all(abs(u) < 1e3 for u in g["u"])


def test_do_step_after_terminate_is_refused(r):
    t = r["after_terminate"]
    assert t["before"] == 0 and t["after"] == 2
    assert "after fmi2Terminate" in t["messages"][0] and t["log_status"] == [3]


def test_garbage_state_is_refused_and_the_instance_keeps_its_state(r):
    s = r["garbage_state"]
    assert s["deserialize"] == 0  # not fmi2Fatal: the bytes become a marked invalid state
    assert "setting the FMU state refused: undecodable bytes" in r["stderr"]
    assert s["q_a"] == s["q_b"]  # the same as a twin that never saw the garbage
    assert s["step_after"] == 0


def test_reference_with_overflowing_outputs_discards(r):
    h = r["huge_reference"]
    assert h["statuses"] == [2, 2]
    assert "is not finite" in h["messages"][0] and "dq_ref[1]" in h["messages"][0]


def test_arm_substep_bounds(r):
    assert r["tiny_substep"]["status"] == 2
    assert "substep = 1e-12 is out of range: must be in [1e-07, 1] s" in \
        r["tiny_substep"]["messages"][0]
    assert r["many_substeps"]["status"] == 2
    assert "1000000 internal steps; at most 100000" in r["many_substeps"]["messages"][0]

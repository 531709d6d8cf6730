"""Bad FMI calls on the project's FMUs: each gets the status FMI prescribes and a message on
the FMI logger, and a refused call never breaks a healthy instance. A call the host should
not have made is fmi2Error (the adapter's FmiCallError, reported by the export library as one
line, no traceback), nothing changes and nothing is latched; a model failure from bad values
is fmi2Discard, latched."""

from __future__ import annotations

import pytest
from _fmu_support import run_scenario

from fmu_export.declaration import declare

ERROR = 3


@pytest.fixture(scope="module")
def r():
    return run_scenario("harden")


def _refused(case: dict, *parts: str) -> str:
    """The case's one message, logged with status fmi2Error, after status fmi2Error."""
    assert case["status"] == ERROR, case
    assert case["log_status"] == [ERROR], case
    [msg] = case["messages"]
    for part in parts:
        assert part in msg, (part, msg)
    return msg


#: IT2AFSTC's last value reference, from its declaration (the FMU numbers its variables 0..)
_LAST_VR = len(declare("IT2AFSTC").variables) - 1
# (case, FMI function, the message's words: reference, type asked, the variable's real type)
WRONG_REFERENCES = [
    ("int_of_real", "fmi2GetInteger", "value reference 10 is not an Integer variable "
                                      "(it is u[1], a Real)"),
    ("bool_of_real", "fmi2GetBoolean", "value reference 0 is not a Boolean variable "
                                       "(it is q[1], a Real)"),
    ("real_of_int", "fmi2GetReal", "value reference 21 is not a Real variable "
                                   "(it is clipped_count, an Integer)"),
    ("string_of_real", "fmi2GetString", "value reference 0 is not a String variable "
                                        "(it is q[1], a Real)"),
    ("unknown_vr", "fmi2GetReal", "value reference 10000 is not a Real variable (this FMU "
                                  f"has value references 0 to {_LAST_VR} only)"),
    ("set_int_of_real", "fmi2SetInteger", "value reference 0 is not an Integer variable "
                                          "(it is q[1], a Real)"),
    ("set_real_unknown", "fmi2SetReal", "value reference 10000 is not a Real variable"),
]


@pytest.mark.parametrize("label,fmi,text", WRONG_REFERENCES)
def test_wrong_value_reference_is_an_error_naming_it(r, label, fmi, text):
    _refused(r["getter"]["cases"][label], f"{fmi} (IT2AFSTC.", text,
             "nothing was read or written")


def test_sets_forbidden_after_initialization_are_errors(r):
    c = r["getter"]["cases"]
    _refused(c["set_output"], "u[1] is an output; setting it after initialization is not "
                              "allowed")
    _refused(c["set_fixed"], "parameter lambda[1] is fixed; setting it after initialization "
                             "is not allowed")


@pytest.mark.parametrize("label,size", [("step_zero", "0.0"), ("step_nan", "nan")])
def test_bad_step_size_is_an_error(r, label, size):
    _refused(r["getter"]["cases"][label], "fmi2DoStep (IT2AFSTC.do_step) failed",
             f"communication step size {size} is out of range: must be finite and > 0")


def test_refused_calls_leave_the_instance_healthy(r):
    g = r["getter"]
    assert g["q1_kept"]  # the set with one good and one unknown reference wrote nothing
    assert g["steps_after"] == [0, 0, 0]  # no latched failure
    assert all(abs(u) < 1e3 for u in g["u"])
    # expected refusals: one line each on stderr, no traceback
    assert "Traceback" not in r["stderr"]
    assert "IT2AFSTC [getter]: fmi2GetInteger (IT2AFSTC.get_integer) failed: value reference " \
        "10 is not an Integer variable" in r["stderr"]


def test_do_step_before_initialization_is_an_error_and_not_latched(r):
    b = r["before_init"]
    _refused(b["early"], "before fmi2ExitInitializationMode is not allowed")
    assert b["then"] == [0, 0]


def test_do_step_and_set_after_terminate_are_errors_get_is_allowed(r):
    t = r["after_terminate"]
    assert t["before"] == 0
    _refused(t["step"], "fmi2DoStep (TwoLinkArm.do_step)", "after fmi2Terminate is not allowed")
    _refused(t["set"], "fmi2SetReal (TwoLinkArm.set_real)",
             "setting Real variables after fmi2Terminate is not allowed")
    assert t["get"] == {"status": 0, "messages": [], "log_status": []}


def test_garbage_states_are_errors_and_the_instance_keeps_its_state(r):
    s = r["garbage_state"]
    _refused(s["deserialize"], "fmi2DeSerializeFMUstate (TwoLinkArm._fmu_state_from_bytes)",
             "768 bytes that are not a serialized state (UnicodeDecodeError")
    _refused(s["not_state"], "the bytes are JSON but not a state of this FMU")
    assert s["bad_phase_deserialize"] == 0  # decodes: refused when set, before any change
    _refused(s["bad_phase_set"], "fmi2SetFMUstate (TwoLinkArm._set_fmu_state)",
             "unknown phase 'bogus'; the instance keeps its state")
    assert s["q_a"] == s["q_b"]  # the same as a twin that never saw the garbage
    assert s["step_after"] == 0


def test_reference_with_overflowing_outputs_discards(r):
    h = r["huge_reference"]
    assert h["statuses"] == [3, 3, 3]  # refused at exitInitializationMode, then no step
    assert "is not finite" in h["messages"][0] and "dq_ref[1]" in h["messages"][0]


def test_arm_substep_bounds(r):
    assert r["tiny_substep"]["status"] == 3  # refused at exitInitializationMode
    assert "substep = 1e-12 is out of range: must be in [1e-07, 1] s" in \
        r["tiny_substep"]["messages"][0]
    assert r["many_substeps"]["status"] == 2
    assert "1000000 internal steps; at most 100000" in r["many_substeps"]["messages"][0]

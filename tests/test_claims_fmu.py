"""README claims on the FMUs, each scenario in a subprocess with the real FMUs.

* "the state holds every variable ...; restoring and deserialising are bit-identical": every
  Real variable and Integer output read right after ``setFMUstate`` (and after a deserialised
  state), before any doStep, equals what was read when the state was taken (exactly).
* "the FMUs equal the in-process loop bit for bit" and "gain_a, gain_b ... are those of the
  standard law": every controller output, the reported gains included, equals the in-process
  controller's (0.0), over a run that meets both signs of s.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from _fmu_support import run_scenario

pytestmark = pytest.mark.fmu

SCRIPT = Path(__file__).resolve().parent / "_fmu_claims_scenarios.py"


@pytest.mark.parametrize("name,kind", [("IT2AFSTC", "controller"), ("FSMC", "controller"),
                                       ("TwoLinkArm", "plant"), ("Reference", "reference")])
def test_values_read_right_after_restoring_a_state_are_the_snapshot(name, kind):
    r = run_scenario("state_reads", name, kind, script=SCRIPT)
    assert r["returncode"] == 0, r["stderr"][-2000:]
    assert r["moved"], r  # the run between snapshot and restore changed outputs
    assert r["after_set"] == [], r
    assert r["after_set_again"] == [], r
    assert r["after_deserialize"] == [], r


@pytest.mark.parametrize("fmu,config", [("IT2AFSTC", "IT2-AFSTC"), ("FSTC", "FSTC"),
                                        ("FSMC", "FSMC")])
def test_every_controller_output_equals_the_in_process_controller(fmu, config):
    r = run_scenario("outputs_vs_inprocess", fmu, config, "400", script=SCRIPT)
    assert r["returncode"] == 0, r["stderr"][-2000:]
    assert r["first_diff"] is None, r["first_diff"]
    assert r["s_signs"] == ["+0", "+1", "-0", "-1"], r
    if fmu != "FSMC":
        assert r["b_nonzero"] > 100, r


def test_the_record_comparator_refuses_nan_and_length_mismatch():
    from _fmu_scenarios import max_diff

    assert max_diff([[1.0, 2.0]], [[1.0, 2.5]]) == 0.5
    with pytest.raises(ValueError, match=r"records have 2 and 1 rows"):
        max_diff([[1.0], [2.0]], [[1.0]])
    with pytest.raises(ValueError, match=r"row 0 has 2 and 1 columns"):
        max_diff([[1.0, 2.0]], [[1.0]])
    with pytest.raises(ValueError, match=r"row 1, column 0 is not finite \(nan, 2.0\)"):
        max_diff([[1.0], [float("nan")]], [[1.0], [2.0]])

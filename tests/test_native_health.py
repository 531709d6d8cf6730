"""Issue 21, the native FMUs: an FMU that returns OK is healthy, a state is a state of this FMU
or it is refused, every step is bounded.

Each case runs in its own process (``tests/_native_glue_cases.py``) against the FMI 2.0 and
FMI 3.0 native FMUs of the shared build; the pseudo-inverse is checked by a small C program
compiled with a controller FMU's shipped sources (``tests/c_host/pinv_check.c``).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from _native_support import extract, native_fmus

HERE = Path(__file__).resolve().parent
CASES = HERE / "_native_glue_cases.py"
VERSIONS = (2, 3)
CONTROLLERS = ("IT2AFSTC", "FSTC", "FSMC")


def fmu(name: str, version: int | str) -> Path:
    """The native FMU (FMI ``version`` 2 or 3) or, for ``version = "py"``, the pythonfmu FMU
    of the same name: the health cases run against both kinds."""
    if version == "py":
        from _fmu_support import built_fmus

        return built_fmus() / f"{name}.fmu"
    return native_fmus() / ("native" if version == 2 else "native-fmi3") / f"{name}.fmu"


def run_case(case: str, *args: object, timeout: float = 300.0) -> None:
    proc = subprocess.run([sys.executable, str(CASES), case, *map(str, args)], cwd=HERE.parent,
                          capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0 and proc.stdout.strip().endswith("ok"), \
        f"{case} {args}:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"


@pytest.mark.parametrize("version", (*VERSIONS, "py"))
@pytest.mark.parametrize("name,value", [("dq[2]", "1e300"), ("dq_ref[1]", "1e155"),
                                        ("q[1]", "-1e300"), ("ddq_ref[2]", "1e300")])
def test_huge_input_is_healthy_or_refused(name: str, value: str, version: int) -> None:
    run_case("huge_input", fmu("IT2AFSTC", version), name, value)


@pytest.mark.parametrize("controller", ["FSTC", "FSMC"])
def test_huge_input_other_controllers(controller: str) -> None:
    run_case("huge_input", fmu(controller, 2), "dq[2]", "1e300")


@pytest.mark.parametrize("version", (*VERSIONS, "py"))
@pytest.mark.parametrize("kind", ["h", "t0"])
def test_time_jump_is_healthy_or_refused(kind: str, version: int) -> None:
    """h = 1e300, and a first step at t = -1e300."""
    run_case("time_jump", fmu("IT2AFSTC", version), kind)


@pytest.mark.parametrize("version", (*VERSIONS, "py"))
@pytest.mark.parametrize("name", ["IT2AFSTC", "TwoLinkArm", "Reference", "Sensor"])
def test_time_overflow_refused(name: str, version: int) -> None:
    """doStep(DBL_MAX, DBL_MAX): lastSuccessfulTime never becomes inf."""
    run_case("time_overflow", fmu(name, version))


@pytest.mark.parametrize("version", VERSIONS)
def test_arm_steps_are_bounded(version: int) -> None:
    run_case("arm_bounded", fmu("TwoLinkArm", version))


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("name", ["IT2AFSTC", "FSMC", "TwoLinkArm", "Reference", "Sensor"])
def test_forged_states_refused(name: str, version: int) -> None:
    run_case("forged_states", fmu(name, version))


@pytest.mark.parametrize("version", VERSIONS)
def test_reference_output_overflow_discards(version: int) -> None:
    run_case("reference_overflow", fmu("Reference", version))


@pytest.mark.parametrize("version", VERSIONS)
def test_deserialize_into_a_given_state(version: int) -> None:
    run_case("deserialize_reuse", fmu("IT2AFSTC", version))


def test_pinv_does_not_skip_non_finite_singular_values(tmp_path: Path) -> None:
    """A G-hat with a NaN or an infinite entry has no pseudo-inverse: u and sigma_min are NaN
    (before: the NaN singular value was skipped as if below the cutoff and u came out finite,
    and an infinite entry gave a finite u and sigma_min)."""
    src = extract(fmu("IT2AFSTC", 2), tmp_path) / "sources"
    exe = tmp_path / "pinv_check"
    files = [f for f in sorted(src.glob("*.c"))  # the controller's code, not the FMU's
             if not f.name.endswith("_model.c") and f.name not in (
                 "model_common.c", "fmu_instance.c", "fmi2_glue.c", "fmi3_glue.c",
                 "model_variables.c")]
    cmd = ["gcc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", f"-I{src}",
           str(HERE / "c_host" / "pinv_check.c"), *map(str, files), "-lm", "-o", str(exe)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    out = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60).stdout
    lines = out.splitlines()
    assert len(lines) == 9, out  # 2 kinds x 4 entries of the 2 x 2 G-hat, and a healthy one
    for line in lines:
        if line.startswith("CASE healthy"):
            assert line.endswith("u_finite=1 sigma_finite=1"), line
        else:
            assert "u_finite=0" in line and "sigma_finite=0" in line, line

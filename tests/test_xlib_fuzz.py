"""Issue 21: the libFuzzer harness ``tests/fuzz/fuzz_xlib.c`` (ASan + UBSan, compiled with the
export library's sources ``fmu_export/c/fmi2_python_slave*.c``) over FMI 2.0 call sequences
against a pythonfmu FMU of the build: instantiation with good and bad GUIDs and resource
locations, the life cycle, sets and gets in and out of range, steps with hostile t and h,
states got, set, serialized, deserialized and forged, reset, free. Its oracle: no sanitizer
report, finite outputs after every OK call, forged non-finite states refused, every host block
given back. The suite runs the README's command as a user does (from a fresh folder, a
relative work folder) for a fixed number of executions with the fixed seed 1, from the seed
corpus in the repository, and reads its table row."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from _fmu_support import built_fmus

pytestmark = pytest.mark.fmu
RUNS = 300
SCRIPT = Path(__file__).resolve().parent / "_fuzz_xlib_support.py"


def test_xlib_fuzz_command_fixed_runs(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, str(SCRIPT), "--fmus", str(built_fmus()),
                           "--out", "work", "--runs", str(RUNS)], cwd=tmp_path,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr[-4000:]
    row = proc.stdout.splitlines()[-1].strip("| ").split(" | ")
    name, executions, _rate, coverage, findings = row
    assert name == "fuzz_xlib_TwoLinkArm" and findings == "0", row
    assert int(executions) >= RUNS, row
    assert float(coverage.rstrip(" %")) > 60.0, row  # the seeds reach most of the library
    assert (tmp_path / "work" / "TwoLinkArm" / "corpus").is_dir()

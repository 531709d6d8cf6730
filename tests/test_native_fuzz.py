"""Issue 21: the libFuzzer harness ``tests/fuzz/fuzz_fmi.c`` (ASan + UBSan, over FMI call
sequences, FMU states and parameters; its oracle: finite outputs after OK, accepted forged
states healthy, bounded steps) against the native FMUs' shipped sources, FMI 2.0 and 3.0:
a fixed number of executions with a fixed seed from the seed corpus in the repository. The
longer campaign: ``python tests/_fuzz_support.py`` (README)."""

from __future__ import annotations

from pathlib import Path

import pytest
from _fuzz_support import compile_harness, run_fuzzer
from _native_support import native_fmus

RUNS = 1000


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", ["IT2AFSTC", "TwoLinkArm", "Reference", "Sensor"])
def test_fuzz_harness_fixed_runs(name: str, version: int, tmp_path: Path) -> None:
    fmu = native_fmus() / ("native" if version == 2 else "native-fmi3") / f"{name}.fmu"
    exe = compile_harness(fmu, tmp_path)
    run = run_fuzzer(exe, tmp_path / "corpus", runs=RUNS, seed=1, timeout=300)
    assert run.returncode == 0 and run.findings == 0, run.output[-4000:]
    assert run.executions >= RUNS, run.output[-2000:]


def test_the_skipped_integer_words_are_the_sensors(tmp_path: Path) -> None:
    """STATE_INTEGERS names the Sensor's integer words as sensor.h lays them out (the first
    member of its model block is the Sensor): delay and seed, the generators, the sample
    count and head; the doubles (settings, delay line) on either side."""
    import subprocess

    from _fuzz_support import STATE_INTEGERS
    from _native_support import extract

    d = extract(native_fmus() / "native" / "Sensor.fmu", tmp_path)
    src = tmp_path / "layout.c"
    src.write_text('#include <stddef.h>\n#include <stdio.h>\n#include "sensor.h"\n'
                   "int main(void) { printf(\"%zu %zu %zu\\n\", offsetof(Sensor, p) + "
                   "offsetof(SensorParams, delay), offsetof(Sensor, line), "
                   "offsetof(SensorParams, quantum) + sizeof(double) * SENSOR_N_CHANNELS);"
                   " return 0; }\n")
    exe = tmp_path / "layout"
    subprocess.run(["gcc", "-std=c99", f"-I{d / 'sources'}", str(src), "-o", str(exe)],
                   check=True, capture_output=True, timeout=60)
    first, line, settings_end = map(int, subprocess.run(
        [str(exe)], check=True, capture_output=True, text=True, timeout=30).stdout.split())
    assert STATE_INTEGERS["Sensor"] == (first, line) and settings_end == first

"""Shared helpers of the FMU tests: one build per test process, FMU hosts under fmpy.

The FMUs are built once per process (``built_fmus()``, cached) into a temporary folder by
running ``build_fmus.py`` in a subprocess; scenarios that load FMUs run in subprocesses of
their own (``run_scenario``) through ``tests/_fmu_scenarios.py`` so a crash of an FMU can never
take pytest down.
"""

from __future__ import annotations

import functools
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = Path(__file__).resolve().parent / "_fmu_scenarios.py"
EXAMPLE_TOML = ROOT / "examples" / "pendulum_it2afstc.toml"
STANDARD = ("IT2AFSTC", "FSTC", "FSMC", "TwoLinkArm", "Reference", "Sensor", "IT2AFSTCsmooth",
            "IT2AFSTCsmoothnoise", "IT2AFSTCrobustG")
GENERIC_NAME = "PendulumIT2AFSTC"


@functools.cache
def built_fmus() -> Path:
    """Build every standard FMU and the example generic one once (shared by the test
    processes, see ``_build_cache``); return the folder."""
    from _build_cache import shared_build

    def build(out: Path) -> None:
        for extra in ([], ["--config", str(EXAMPLE_TOML), "--name", GENERIC_NAME]):
            subprocess.run([sys.executable, str(ROOT / "build_fmus.py"), "--out", str(out),
                            *extra], check=True, cwd=ROOT, capture_output=True, text=True)

    return shared_build("pythonfmu", build)


def run_scenario(name: str, *args: str, timeout: float = 300.0,
                 python: str | None = None, script: Path = SCENARIOS,
                 fmu_dir: Path | None = None) -> dict:
    """Run a scenario of ``_fmu_scenarios.py`` (or of ``script``) in a subprocess on the FMUs
    of ``fmu_dir`` (default: the pythonfmu ones, :func:`built_fmus`); return its JSON result.

    The result carries ``returncode`` and ``stderr`` besides the scenario's own keys.
    """
    proc = subprocess.run(
        [python or sys.executable, str(script), name, str(fmu_dir or built_fmus()), *args],
        capture_output=True, text=True, timeout=timeout, cwd=str(ROOT),
    )
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    result = json.loads(lines[-1][len("RESULT "):]) if lines else {}
    result["returncode"] = proc.returncode
    result["stderr"] = proc.stderr
    if not lines:
        raise AssertionError(f"scenario {name} printed no result (rc={proc.returncode}):\n"
                             f"{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
    return result

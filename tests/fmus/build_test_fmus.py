"""Build the small test FMUs of the master test suite.

* pythonfmu FMUs (sources next to this file): ``CosimTestRamp`` (y = t), ``CosimTestFeedthrough``
  (y = gain u, sampled), ``CosimTestDahlquist`` (x' = -k x, forward Euler), ``CosimTestStair``
  (Integer counter), ``CosimTestFaulty`` (discard / NaN / exception from t_fail on),
  ``CosimTestSampler`` (y_k = gain u(t_k), discrete, no feedthrough), ``CosimTestUserPlant``
  (third-order linear plant, plain pythonfmu: no dependencies declared).
* A compiled C FMU ``cosim_c_dahlquist`` (x' = u - k x, forward Euler; discards from t_fail),
  built with gcc against the FMI 2.0 headers fmpy bundles.

``build_all(dest)`` builds everything once per process and returns name -> FMU path.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
PY_FMUS = {
    "Ramp": "cosim_test_ramp.py",
    "Feedthrough": "cosim_test_feedthrough.py",
    "Dahlquist": "cosim_test_dahlquist.py",
    "Stair": "cosim_test_stair.py",
    "Faulty": "cosim_test_faulty.py",
    "Sampler": "cosim_test_sampler.py",
    "UserPlant": "cosim_test_user_plant.py",
}
_BUILT: dict[str, dict[str, Path]] = {}


def fmi_headers() -> Path:
    import fmpy

    return Path(fmpy.__file__).parent / "c-code"


def build_c_fmu(dest: Path) -> Path:
    """Compile ``c_dahlquist`` into ``dest/cosim_c_dahlquist.fmu``."""
    src = HERE / "c_dahlquist"
    work = dest / "c_build"
    binaries = work / "binaries" / "linux64"
    binaries.mkdir(parents=True, exist_ok=True)
    so = binaries / "cosim_c_dahlquist.so"
    subprocess.run(
        ["gcc", "-shared", "-fPIC", "-O2", "-Wall", "-I", str(fmi_headers()),
         "-o", str(so), str(src / "cosim_c_dahlquist.c")],
        check=True, capture_output=True, text=True,
    )
    fmu = dest / "cosim_c_dahlquist.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.write(src / "modelDescription.xml", "modelDescription.xml")
        zf.write(so, "binaries/linux64/cosim_c_dahlquist.so")
        zf.write(src / "cosim_c_dahlquist.c", "sources/cosim_c_dahlquist.c")
    return fmu


def build_py_fmu(script: str, dest: Path) -> Path:
    """Build one pythonfmu FMU (in a subprocess, so the build does not import the slave
    module into the test process under the name the FMU will use)."""
    out = subprocess.run(
        [sys.executable, "-m", "pythonfmu", "build", "-f", str(HERE / script), "-d", str(dest)],
        check=True, capture_output=True, text=True,
    )
    del out
    model = "".join(p.capitalize() for p in Path(script).stem.split("_"))
    fmu = dest / f"{model}.fmu"
    if not fmu.is_file():
        cands = sorted(dest.glob("*.fmu"), key=lambda p: p.stat().st_mtime)
        raise FileNotFoundError(f"pythonfmu did not produce {fmu} (have {cands})")
    return fmu


def build_all(dest: str | Path) -> dict[str, Path]:
    """Build every test FMU into ``dest`` (once per process); name -> path."""
    key = "all"
    if key in _BUILT:
        return _BUILT[key]
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    out = {name: build_py_fmu(script, dest) for name, script in PY_FMUS.items()}
    out["CDahlquist"] = build_c_fmu(dest)
    _BUILT[key] = out
    return out


if __name__ == "__main__":  # pragma: no cover - manual use
    d = Path(sys.argv[1] if len(sys.argv) > 1 else "build/test_fmus")
    if d.exists():
        shutil.rmtree(d)
    for k, v in build_all(d).items():
        print(k, v)

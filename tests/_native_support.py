"""Helpers of the native-FMU host tests and benchmarks: build the native FMUs once, compile the
plain C host ``tests/c_host/loop_host.c`` (Linux, win64, sanitizers), write its plan from an SSP
and the FMUs' model descriptions, run it in a subprocess and read its results back.

The C host runs a system Gauss-Seidel exactly as ``cosim.engine.master.Master`` does (see the
comment at the top of ``loop_host.c``); :func:`write_plan` takes the order, connections and
parameters from the SSP through this project's own reader, the value references and types from
each FMU's model description (fmpy's reader), so nothing here is specific to the paper loop.
"""

from __future__ import annotations

import functools
import os
import shutil
import subprocess
import sys
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = [
    "ROOT",
    "HOST_SRC",
    "NATIVE_NAMES",
    "HostResult",
    "fmpy_include",
    "native_fmus",
    "compile_host",
    "extract",
    "write_plan",
    "run_host",
    "read_csv",
    "build_native",
    "clean_env",
    "wine_env",
    "AARCH64_SYSROOT",
    "format_real_values",
    "compile_format_dump",
    "format_real_mismatches",
    "source_files",
]

ROOT = Path(__file__).resolve().parents[1]
HOST_SRC = Path(__file__).resolve().parent / "c_host" / "loop_host.c"
NATIVE_NAMES = ("IT2AFSTC", "FSTC", "FSMC", "TwoLinkArm", "Reference")
_PLATFORM = {(2, "linux64"): "linux64", (2, "win64"): "win64",
             (3, "linux64"): "x86_64-linux", (3, "win64"): "x86_64-windows",
             (3, "aarch64-linux"): "aarch64-linux"}
_SUFFIX = {"linux64": ".so", "win64": ".dll", "aarch64-linux": ".so"}
#: The aarch64 C runtime's root for qemu-aarch64 (Debian libc6-dev-arm64-cross).
AARCH64_SYSROOT = Path("/usr/aarch64-linux-gnu")


def fmpy_include() -> Path:
    """fmpy's copy of the standard FMI 2.0 / 3.0 headers (DESIGN.md section 6)."""
    import fmpy

    return Path(fmpy.__file__).resolve().parent / "c-code"


def build_native(out: Path, fmi: str = "2,3", timeout: float = 900.0) -> Path:
    """``build_fmus.py --native --fmi FMI --out OUT`` in a subprocess; returns ``out``."""
    proc = subprocess.run([sys.executable, str(ROOT / "build_fmus.py"), "--native", "--fmi", fmi,
                           "--out", str(out)], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout)
    if proc.returncode != 0:
        raise RuntimeError(f"native build failed (rc={proc.returncode}):\n"
                           f"{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
    return out


@functools.cache
def native_fmus() -> Path:
    """Build the five native FMUs (FMI 2.0 and 3.0) once per process into a temporary folder:
    FMI 2.0 in ``<dir>/native/<Name>.fmu``, FMI 3.0 in ``<dir>/native-fmi3/<Name>.fmu``.

    ``NATIVE_FMUS_DIR=<out of build_fmus.py --native --fmi 2,3>`` uses FMUs built before
    (while developing; the tests then judge those FMUs, not today's sources).
    """
    given = os.environ.get("NATIVE_FMUS_DIR")
    if given:
        return Path(given)
    from _build_cache import shared_build

    from fmu_export.native_build import select_platforms

    # keyed on the platforms too: installing a cross compiler gives a fresh build
    return shared_build("native-" + "+".join(select_platforms()[0]), build_native)


def compile_host(dest: Path, target: str = "linux64", sanitize: bool = False,
                 debug: bool = False, timeout: float = 120.0) -> Path:
    """Compile ``loop_host.c`` into ``dest`` (``-Wall -Wextra -Werror``, C99).

    ``target="win64"`` cross-compiles with mingw-w64 (``loop_host.exe``),
    ``target="aarch64-linux"`` with ``aarch64-linux-gnu-gcc`` (``loop_host_aarch64``, run it
    under ``qemu-aarch64 -L`` :data:`AARCH64_SYSROOT`); ``sanitize`` adds
    ``-fsanitize=address,undefined``; ``debug`` compiles ``-O0 -g`` (for valgrind).
    """
    dest.mkdir(parents=True, exist_ok=True)
    flags = ["-std=c99", "-Wall", "-Wextra", "-Werror", f"-I{fmpy_include()}"]
    flags += ["-O0", "-g"] if debug or sanitize else ["-O2"]
    if target == "win64":
        cc = shutil.which("x86_64-w64-mingw32-gcc")
        if cc is None:
            raise RuntimeError("x86_64-w64-mingw32-gcc not found (Debian gcc-mingw-w64-x86-64)")
        exe = dest / "loop_host.exe"
        cmd = [cc, *flags, str(HOST_SRC), "-o", str(exe)]
    elif target == "aarch64-linux":
        cc = shutil.which("aarch64-linux-gnu-gcc")
        if cc is None:
            raise RuntimeError("aarch64-linux-gnu-gcc not found (Debian gcc-aarch64-linux-gnu "
                               "libc6-dev-arm64-cross)")
        exe = dest / "loop_host_aarch64"
        cmd = [cc, *flags, str(HOST_SRC), "-ldl", "-o", str(exe)]
    else:
        cc = shutil.which("gcc") or shutil.which("cc")
        if cc is None:
            raise RuntimeError("no C compiler (gcc) found")
        exe = dest / ("loop_host_asan" if sanitize else "loop_host")
        if sanitize:
            flags += ["-fsanitize=address,undefined", "-fno-omit-frame-pointer",
                      "-fno-sanitize-recover=all"]
        cmd = [cc, *flags, str(HOST_SRC), "-ldl", "-o", str(exe)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    if proc.returncode != 0:
        raise RuntimeError(f"compiling the host failed: {' '.join(cmd)}\n{proc.stderr}")
    return exe


def extract(fmu: Path, dest: Path) -> Path:
    """Unzip ``fmu`` into ``dest/<stem>`` (once) and return that folder."""
    d = dest / fmu.stem
    if not d.is_dir():
        with zipfile.ZipFile(fmu) as zf:
            zf.extractall(d)
    return d


def format_real_values(n: int = 20000, seed: int = 5) -> list[float]:
    """Doubles for the check of the native messages' formatter against ``repr``: every
    boundary of repr's positional range (1e-5..1e16 and their neighbours), whole numbers and
    short decimals of every magnitude, signed zeros, subnormals, the extremes, and ``n``
    random bit patterns (finite, NaN and infinities included)."""
    import math
    import random
    import struct

    rng = random.Random(seed)
    xs = [0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, sys.float_info.max,
          -sys.float_info.max, math.inf, -math.inf, math.nan, 0.1, 0.5, 1.0, -1.0, 1 / 3]
    for e in range(-12, 25):
        for m in (1.0, 1.5, 9.999999999999998, 1.2345678901234567, 7.0):
            x = m * 10.0 ** e
            xs += [x, -x, math.nextafter(x, math.inf), math.nextafter(x, -math.inf)]
    xs += [float(k) for k in (10**15 - 1, 10**15, 10**16 - 2, 10**16, 2**53, 2**53 + 2)]
    xs += [struct.unpack("<d", rng.getrandbits(64).to_bytes(8, "little"))[0]
           for _ in range(n)]
    return xs


def compile_format_dump(fmu_dir: Path, dest: Path, target: str = "linux64") -> Path:
    """``tests/c_host/format_real_dump.c`` linked with the shipped sources of the FMU unzipped
    in ``fmu_dir`` for ``target`` (linux64 with gcc, win64 with mingw-w64)."""
    cc, exe = (("x86_64-w64-mingw32-gcc", dest / "format_real_dump.exe") if target == "win64"
               else ("gcc", dest / "format_real_dump"))
    subprocess.run([cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror",
                    f"-I{fmu_dir / 'sources'}", f"-I{fmpy_include()}",
                    str(HOST_SRC.parent / "format_real_dump.c"),
                    *map(str, source_files(fmu_dir)), "-lm", "-o", str(exe)],
                   check=True, capture_output=True, text=True, timeout=120)
    return exe


def format_real_mismatches(run: Sequence[str], dest: Path,
                           env: Mapping[str, str] | None = None) -> list[tuple[float, str]]:
    """``(x, text)`` for every value of :func:`format_real_values` that the compiled
    ``format_real_dump`` (``run``: its command, e.g. under wine) writes otherwise than
    Python's repr (``dest``: where the values file goes)."""
    import numpy as np

    xs = format_real_values()
    data = dest / "values.bin"
    np.array(xs, dtype=np.float64).tofile(data)
    proc = subprocess.run([*run, str(data)], env=env, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = proc.stdout.splitlines()
    assert len(out) == len(xs), len(out)
    return [(x, got) for x, got in zip(xs, out) if got != repr(x)]


def source_files(d: Path) -> list[Path]:
    """The shipped source files of the FMU unzipped in ``d`` (FMI 2.0: ``<SourceFiles>``;
    FMI 3.0: ``sources/buildDescription.xml``)."""
    from xml.etree import ElementTree as ET

    root = ET.parse(d / "modelDescription.xml").getroot()
    if root.get("fmiVersion", "").startswith("2"):
        names = [f.get("name") for f in root.iterfind("CoSimulation/SourceFiles/File")]
    else:
        bd = ET.parse(d / "sources" / "buildDescription.xml").getroot()
        names = [f.get("name") for f in bd.iter("SourceFile")]
    assert names, f"{d.name}: no source files listed"
    return [d / "sources" / n for n in names]


def _win_path(p: Path) -> str:
    """A POSIX path as wine sees it (drive Z: maps to /)."""
    return "Z:" + str(p).replace("/", "\\")


def _fmt_real(x: float) -> str:
    return repr(float(x))


@dataclass
class _Comp:
    name: str
    dir: Path
    md: Any
    vars: dict[str, Any] = field(default_factory=dict)


def write_plan(path: Path, ssp: Path, fmi: int = 2, platform: str = "linux64",
               steps: int = 1000, step: float = 1e-3,
               params: Mapping[str, Any] | None = None,
               record: Sequence[str] | None = None, csv: Path | None = None,
               unzip_root: Path | None = None,
               fmus: Mapping[str, Path] | None = None) -> list[str]:
    """Write the C host's plan for the system of ``ssp`` and return the recorded names.

    Order, connections and parameters (the SSP's, updated with ``params``) are those
    ``cosim.engine.master.Master`` uses; value references and types come from each FMU's model
    description. ``fmi=3`` needs FMI 3.0 FMUs in the SSP. ``record``: ``"Comp.var"`` names
    (default: every Real output of every component, in component order). ``fmus``:
    component -> FMU file replacing the SSP's (e.g. the FMI 3.0 twin of each FMU).
    """
    from fmpy import read_model_description

    from cosim.engine.master import Master

    unzip_root = Path(unzip_root or path.parent / "unzipped")
    with Master(ssp, step=step) as m:
        order = list(m.order)
        system = m.system
    comps: dict[str, _Comp] = {}
    sources = {n: Path(p) for n, p in system.components.items()}
    sources.update({n: Path(p) for n, p in (fmus or {}).items()})
    for name in order:
        d = extract(sources[name], unzip_root / f"{name}_fmi{fmi}")
        md = read_model_description(str(d))
        if int(md.fmiVersion.split(".")[0]) != fmi:
            raise ValueError(f"component {name}: FMI {md.fmiVersion}, the plan asks for {fmi}")
        comps[name] = _Comp(name, d, md, {v.name: v for v in md.modelVariables})
    index = {n: i for i, n in enumerate(order)}
    win = platform == "win64"
    lines = [f"fmi {fmi}", f"step {_fmt_real(step)}", f"steps {int(steps)}",
             f"start {_fmt_real(system.start_time or 0.0)}"]
    for name in order:
        c = comps[name]
        ident = c.md.coSimulation.modelIdentifier
        lib = c.dir / "binaries" / _PLATFORM[(fmi, platform)] / (ident + _SUFFIX[platform])
        if not lib.is_file():
            raise FileNotFoundError(f"component {name}: no {lib.relative_to(c.dir)} in the FMU")
        res = c.dir / "resources"
        if fmi == 2:
            token = c.md.guid
            resource = ("file:///" + _win_path(res).replace("\\", "/") if win
                        else res.as_uri()) if res.is_dir() else "-"
        else:
            token = c.md.instantiationToken
            resource = (_win_path(res) + "\\" if win else str(res) + "/") if res.is_dir() else "-"
        if any(ch.isspace() for ch in token + resource):
            raise ValueError(f"component {name}: token/resource path contains blanks")
        lines.append(f"unit {name} {token} {resource} {_win_path(lib) if win else lib}")
    values: dict[str, Any] = dict(system.parameters)
    values.update(params or {})
    for key, value in values.items():
        comp, _, vname = key.partition(".")
        v = comps[comp].vars[vname]
        i = index[comp]
        if v.type in ("Real", "Float64", "Float32"):
            lines.append(f"set {i} R {v.valueReference} {_fmt_real(value)}")
        elif v.type in ("Integer", "Int32", "Enumeration"):
            lines.append(f"set {i} I {v.valueReference} {int(value)}")
        elif v.type == "Boolean":
            b = value if isinstance(value, bool) else str(value).lower() in ("1", "true")
            lines.append(f"set {i} B {v.valueReference} {int(bool(b))}")
        else:
            lines.append(f"set {i} S {v.valueReference} {value}")
    for cn in system.connections:
        src = comps[cn.start_element].vars[cn.start_connector]
        dst = comps[cn.end_element].vars[cn.end_connector]
        lines.append(f"conn {index[cn.start_element]} {src.valueReference} "
                     f"{index[cn.end_element]} {dst.valueReference}")
    if record is None:
        record = [f"{n}.{v.name}" for n in order for v in comps[n].md.modelVariables
                  if v.causality == "output" and v.type in ("Real", "Float64")]
    for key in record:
        comp, _, vname = key.partition(".")
        v = comps[comp].vars[vname]
        lines.append(f"rec {index[comp]} {v.valueReference} {key}")
    if csv is not None:
        lines.append(f"csv {_win_path(csv) if win else csv}")
    path.write_text("\n".join(lines) + "\n")
    return list(record)


@dataclass
class HostResult:
    """What the C host printed: exit code, periods done, final values, checksum, wall and
    processor time of the stepping loop."""

    returncode: int
    steps: int
    final: dict[str, float]
    checksum: str
    wall_s: float
    cpu_s: float
    stdout: str
    stderr: str


def clean_env(extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """This environment without any PYTHON* variable and without LD_PRELOAD."""
    env = {k: v for k, v in os.environ.items()
           if not k.startswith("PYTHON") and k not in ("LD_PRELOAD", "LD_LIBRARY_PATH")}
    env.update(extra or {})
    return env


def wine_env(prefix: Path) -> dict[str, str]:
    """Environment for wine64 with its own prefix and no debug output."""
    return clean_env({"WINEPREFIX": str(prefix), "WINEDEBUG": "-all", "WINEDLLOVERRIDES":
                      "mscoree,mshtml="})


def run_host(cmd: Sequence[str], plan: Path, env: Mapping[str, str] | None = None,
             timeout: float = 120.0) -> HostResult:
    """Run the host (``cmd`` + the plan) in a subprocess and parse what it printed."""
    proc = subprocess.run([*map(str, cmd), str(plan)], capture_output=True, text=True,
                          env=dict(env) if env is not None else clean_env(), timeout=timeout)
    steps, final, checksum, wall, cpu = -1, {}, "", float("nan"), float("nan")
    for ln in proc.stdout.splitlines():
        parts = ln.strip().split()
        if not parts:
            continue
        if parts[0] == "STEPS":
            steps = int(parts[1])
        elif parts[0] == "FINAL":
            final[parts[1]] = float(parts[2])
        elif parts[0] == "CHECKSUM":
            checksum = parts[1]
        elif parts[0] == "WALL_S":
            wall = float(parts[1])
        elif parts[0] == "CPU_S":
            cpu = float(parts[1])
    return HostResult(proc.returncode, steps, final, checksum, wall, cpu, proc.stdout,
                      proc.stderr)


def read_csv(path: Path) -> dict[str, Any]:
    """The host's CSV as ``{column: numpy array}``."""
    import numpy as np

    with open(path) as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {h: data[:, j] for j, h in enumerate(header)}


if __name__ == "__main__":  # pragma: no cover - manual use
    print(native_fmus())

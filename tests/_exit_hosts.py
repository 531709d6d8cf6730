"""Hosts that load an FMU, step it and *exit*, counted for aborts (issue 15).

Used by ``tests/test_exit_clean.py`` and runnable on its own to print the exit table::

    python tests/_exit_hosts.py [--runs N] [--c-runs M] [--fmu-dir DIR] [--venv DIR]

It creates (or reuses) a clean virtual environment holding only fmpy and numpy (no pythonfmu,
no project, no dev extra: the dev extra changes the outcome), builds the five FMUs unless
``--fmu-dir`` is given, extracts each once, then runs ``N`` fmpy processes per FMU (half of them
call ``terminate`` and ``freeInstance`` before exiting, half exit with the instance alive), and
``M`` runs of the C host ``tests/c_host/fmi2_host.c`` and ``M`` runs of the multi-FMU C host
``tests/c_host/fmi2_multi_host.c`` with the paper loop's three FMUs (both return normally from
``main``).
A run "aborts" when it dies with SIGABRT (return code -6, or 134 through a shell).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import os
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

ROOT = Path(__file__).resolve().parents[1]
C_SRC = ROOT / "tests" / "c_host" / "fmi2_host.c"
C_MULTI_SRC = ROOT / "tests" / "c_host" / "fmi2_multi_host.c"
#: The FMUs of the paper loop, run together by the multi-FMU C host.
PAPER_LOOP = ("IT2AFSTC", "TwoLinkArm", "Reference")
FIVE = ("IT2AFSTC", "FSTC", "FSMC", "TwoLinkArm", "Reference")
ABORT_CODES = (-6, 134)

#: The tool user's script: load with fmpy, step 20 times, optionally free, exit normally.
FMPY_HOST = r'''
import sys
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
d, free = sys.argv[1], sys.argv[2] == "free"
md = read_model_description(d)
s = FMU2Slave(guid=md.guid, unzipDirectory=d,
              modelIdentifier=md.coSimulation.modelIdentifier, instanceName="exit")
s.instantiate()
s.setupExperiment(startTime=0.0)
s.enterInitializationMode()
s.exitInitializationMode()
for k in range(20):
    s.doStep(currentCommunicationPoint=k * 1e-3, communicationStepSize=1e-3)
outs = [v.valueReference for v in md.modelVariables if v.causality == "output"
        and v.type == "Real"]
vals = s.getReal(outs)
if free:
    s.terminate()
    s.freeInstance()
print("DONE", len(vals), all(v == v for v in vals))
'''


def make_clean_venv(dest: Path) -> Path:
    """A venv at ``dest`` with fmpy and numpy only (pip from the local index/cache)."""
    py = dest / "bin" / "python"
    if py.exists():
        return dest
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(dest)], check=True)
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q",
                    "fmpy", "numpy"], check=True, capture_output=True, text=True, timeout=600)
    return dest


def site_packages(venv: Path) -> Path:
    """The site-packages folder of a venv."""
    return next((venv / "lib").glob("python3*/site-packages"))


def build_fmus(out: Path) -> Path:
    """Build the five standard FMUs into ``out`` with this project's build script."""
    script = ROOT / "build_fmus.py"
    if not script.exists():  # after the layout change
        cmd = [sys.executable, "-m", "fmu_export.build", "--out", str(out)]
    else:
        cmd = [sys.executable, str(script), "--out", str(out)]
    subprocess.run(cmd, check=True, cwd=ROOT, capture_output=True, text=True, timeout=900)
    return out


def extract(fmu: Path, dest: Path) -> tuple[Path, str, dict[str, int]]:
    """Unzip an FMU; return (folder, guid, name -> value reference)."""
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(dest)
    md = ET.parse(dest / "modelDescription.xml").getroot()
    vr = {sv.get("name"): int(sv.get("valueReference")) for sv in md.find("ModelVariables")}
    return dest, md.get("guid"), vr


def clean_env() -> dict[str, str]:
    """The environment without PYTHON* variables or LD_PRELOAD (a tool user's shell)."""
    return {k: v for k, v in os.environ.items()
            if not k.startswith("PYTHON") and k != "LD_PRELOAD"}


def run_fmpy_once(python: Path, fmu_dir: Path, free: bool,
                  cwd: Path) -> subprocess.CompletedProcess:
    """One fmpy process on an extracted FMU."""
    mode = "free" if free else "keep"
    return subprocess.run([str(python), "-c", FMPY_HOST, str(fmu_dir), mode],
                          capture_output=True, text=True, env=clean_env(), cwd=str(cwd),
                          timeout=120)


def compile_c_host(out: Path, src: Path = C_SRC) -> Path:
    """Compile a C host of tests/c_host against fmpy's FMI 2.0 headers."""
    import fmpy

    inc = Path(fmpy.__file__).parent / "c-code"
    exe = out / src.stem
    subprocess.run(["gcc", "-O2", "-std=c99", "-Wall", "-Wextra", "-Werror", f"-I{inc}",
                    str(src), "-ldl", "-o", str(exe)], check=True, capture_output=True,
                   text=True)
    return exe


def host_env(pythonpath: Path | None, extra_env: dict[str, str] | None = None) -> dict[str, str]:
    """The C hosts' environment: no LD_PRELOAD; PYTHONPATH names a site-packages with numpy."""
    env = clean_env()
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath)
    env["PYTHONNOUSERSITE"] = "1"
    env.update(extra_env or {})
    return env


def run_multi_host_once(exe: Path, fmus: list[tuple[Path, str, str]], steps: int,
                        pythonpath: Path | None,
                        extra_env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """One run of the multi-FMU C host over ``(folder, model identifier, guid)`` triples."""
    args = [str(a) for triple in fmus for a in triple]
    return subprocess.run([str(exe), str(steps), "0.001", *args], capture_output=True,
                          text=True, env=host_env(pythonpath, extra_env), timeout=300)


def run_c_host_once(exe: Path, fmu_dir: Path, name: str, guid: str, steps: int,
                    ins: list[str], outs: list[int], pythonpath: Path | None,
                    extra_env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """One C host run (no LD_PRELOAD; PYTHONPATH names a site-packages with numpy)."""
    return subprocess.run([str(exe), str(fmu_dir), name, guid, str(steps), "0.001", *ins, "--",
                           *map(str, outs)], capture_output=True, text=True,
                          env=host_env(pythonpath, extra_env), timeout=300)


def fmpy_table(python: Path, dirs: dict[str, Path], runs: int, cwd: Path,
               workers: int = 2) -> tuple[list[tuple[str, int, int]], list[str]]:
    """Run ``runs`` fmpy processes per FMU (alternating free/keep) in parallel.

    Returns rows ``(host, runs, aborts)`` per FMU and mode, and the failure texts of runs that
    did not end with return code 0 and a DONE line.
    """
    jobs = [(name, k % 2 == 0) for name in dirs for k in range(runs)]
    counts: dict[tuple[str, bool], list[int]] = {}
    problems: list[str] = []
    with concurrent.futures.ThreadPoolExecutor(workers) as ex:
        futs = {ex.submit(run_fmpy_once, python, dirs[n], free, cwd): (n, free)
                for n, free in jobs}
        for fut in concurrent.futures.as_completed(futs):
            n, free = futs[fut]
            proc = fut.result()
            c = counts.setdefault((n, free), [0, 0])
            c[0] += 1
            if proc.returncode in ABORT_CODES:
                c[1] += 1
            if proc.returncode != 0 or "DONE" not in proc.stdout:
                problems.append(f"{n} free={free} rc={proc.returncode}: "
                                f"{proc.stdout[-300:]} {proc.stderr[-600:]}")
    rows = [(f"fmpy {n} {'free' if free else 'no free'}", c[0], c[1])
            for (n, free), c in sorted(counts.items())]
    return rows, problems


ARM_IN = ["q[1]", "q[2]", "dq[1]", "dq[2]", "q_ref[1]", "q_ref[2]", "dq_ref[1]", "dq_ref[2]",
          "ddq_ref[1]", "ddq_ref[2]"]
IN_VALUES = [1.0, 0.3, -0.2, 0.1, 0.8, 0.6, 0.5, -0.4, -0.7, -0.6]


def main(argv: list[str] | None = None) -> int:
    """Print the exit table (host, runs, aborts)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=12, help="fmpy processes per FMU (default 12)")
    ap.add_argument("--c-runs", type=int, default=10, help="C host runs (default 10)")
    ap.add_argument("--fmu-dir", help="folder with the five built FMUs (default: build them)")
    ap.add_argument("--venv", help="clean venv to create or reuse (default: a temp folder)")
    ap.add_argument("--preload", action="store_true",
                    help="run the C host with LD_PRELOAD=libpython (needed by pythonfmu's binary)")
    args = ap.parse_args(argv)
    if not 1 <= args.runs <= 1000 or not 0 <= args.c_runs <= 1000:
        ap.error("--runs must be in [1, 1000] and --c-runs in [0, 1000]")
    with tempfile.TemporaryDirectory(prefix="exit_hosts_") as td:
        tmp = Path(td)
        venv = make_clean_venv(Path(args.venv) if args.venv else tmp / "venv")
        fmus = Path(args.fmu_dir) if args.fmu_dir else build_fmus(tmp / "fmus")
        dirs = {n: extract(fmus / f"{n}.fmu", tmp / "x" / n)[0] for n in FIVE}
        rows, problems = fmpy_table(venv / "bin" / "python", dirs, args.runs, tmp)
        if args.c_runs:
            exe = compile_c_host(tmp)
            d, guid, vr = extract(fmus / "IT2AFSTC.fmu", tmp / "c" / "IT2AFSTC")
            ins = [f"{vr[n]}={v!r}" for n, v in zip(ARM_IN, IN_VALUES)]
            outs = [vr["u[1]"], vr["u[2]"]]
            extra = {}
            if args.preload:
                import sysconfig

                extra = {"LD_PRELOAD": str(Path(sysconfig.get_config_var("LIBDIR"))
                                           / sysconfig.get_config_var("LDLIBRARY")),
                         "PYTHONHOME": sys.base_prefix}
            aborts = 0
            for _ in range(args.c_runs):
                proc = run_c_host_once(exe, d, "IT2AFSTC", guid, 200, ins, outs,
                                       site_packages(venv), extra)
                aborts += proc.returncode in ABORT_CODES
                if proc.returncode != 0:
                    problems.append(f"C host rc={proc.returncode}: {proc.stdout[-300:]} "
                                    f"{proc.stderr[-600:]}")
            rows.append(("C host (return from main)", args.c_runs, aborts))
            multi = compile_c_host(tmp, C_MULTI_SRC)
            loop = []
            for n in PAPER_LOOP:
                dn, gn, _ = extract(fmus / f"{n}.fmu", tmp / "m" / n)
                loop.append((dn, n, gn))
            aborts = 0
            for _ in range(args.c_runs):
                proc = run_multi_host_once(multi, loop, 1000, site_packages(venv), extra)
                aborts += proc.returncode in ABORT_CODES
                if proc.returncode != 0:
                    problems.append(f"multi C host rc={proc.returncode}: {proc.stdout[-300:]} "
                                    f"{proc.stderr[-600:]}")
            rows.append(("C host, 3 FMUs (return from main)", args.c_runs, aborts))
        print(f"{'host':40s} {'runs':>5s} {'aborts':>6s}")
        for host, n, a in rows:
            print(f"{host:40s} {n:5d} {a:6d}")
        fm = [r for r in rows if r[0].startswith("fmpy")]
        tot, ab = sum(r[1] for r in fm), sum(r[2] for r in fm)
        print(f"{'fmpy total':40s} {tot:5d} {ab:6d}")
        for p in problems[:5]:
            print("PROBLEM", p[:900], file=sys.stderr)
        print(f"{len(problems)} runs did not exit 0", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Build and run the libFuzzer harness ``tests/fuzz/fuzz_fmi.c`` against a native FMU's shipped
sources (FMI 2.0: ``<SourceFiles>``; FMI 3.0: ``sources/buildDescription.xml``), with ASan and
UBSan; optionally with clang's source coverage to measure the line coverage of a corpus.

``python tests/_fuzz_support.py --fmus DIR --seconds 120 --out WORK`` runs the longer campaign
of the README (every native FMU, FMI 2.0 and 3.0 of ``DIR``, the output of
``build_fmus.py --native --fmi 2,3``) and prints the fuzzing table (harness, executions, line
coverage of the FMU's sources, findings).
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from _native_support import extract, fmpy_include, source_files

__all__ = ["HARNESS", "SEEDS", "FuzzRun", "compile_harness", "line_coverage", "replay_coverage",
           "run_fuzzer"]

#: Byte ranges [from, to) of a model's state block that hold integers, not doubles (any bit
#: pattern: the harness's finiteness scan skips them), by model identifier. sensor_model.c's
#: SensorData: delay and seed at 64, the four PCG64 generators at 80, samples and head to 224.
STATE_INTEGERS = {"Sensor": (64, 224)}

HERE = Path(__file__).resolve().parent
HARNESS = HERE / "fuzz" / "fuzz_fmi.c"
SEEDS = HERE / "fuzz" / "corpus" / "seeds"


def compile_harness(fmu: Path, dest: Path, coverage: bool = False) -> Path:
    """The harness for ``fmu`` (its FMI version from the model description) as an executable
    in ``dest``: ``clang -fsanitize=fuzzer,address,undefined`` (``coverage``: plus
    ``-fprofile-instr-generate -fcoverage-mapping``)."""
    cc = shutil.which("clang")
    if cc is None:
        raise RuntimeError("clang not found (Debian clang and libclang-rt-14-dev)")
    d = extract(fmu, dest)
    text = (d / "modelDescription.xml").read_text()
    version = 2 if 'fmiVersion="2' in text else 3
    model = re.search(r'modelIdentifier="([^"]+)"', text).group(1)
    integers = ",".join(map(str, STATE_INTEGERS.get(model, (0, 0))))
    exe = dest / f"fuzz_{fmu.stem}_fmi{version}{'_cov' if coverage else ''}"
    cmd = [cc, "-std=c99", "-g", "-O1", f"-DFUZZ_FMI={version}",
           f"-DFUZZ_STATE_INTEGERS={integers}",
           "-fsanitize=fuzzer,address,undefined", "-fno-sanitize-recover=all",
           "-Wall", "-Wextra", "-Werror", f"-I{d / 'sources'}", f"-I{fmpy_include()}"]
    if coverage:
        cmd += ["-fprofile-instr-generate", "-fcoverage-mapping"]
    cmd += [str(HARNESS), *map(str, source_files(d)), "-lm", "-o", str(exe)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    if proc.returncode != 0:
        raise RuntimeError(f"compiling the harness failed: {' '.join(cmd)}\n{proc.stderr}")
    return exe


@dataclass
class FuzzRun:
    """What a libFuzzer run reported."""

    returncode: int
    executions: int
    findings: int
    output: str


def run_fuzzer(exe: Path, corpus: Path, runs: int | None = None, seconds: int | None = None,
               seed: int = 1, timeout: float = 600.0, seeds: Path = SEEDS,
               env: dict[str, str] | None = None) -> FuzzRun:
    """Run the harness over a copy of the seeds in ``corpus`` (grown by the run): ``runs``
    executions or ``seconds`` of fuzzing, fixed ``seed``; findings are written next to it.
    ``seeds``: the seed folder (default: the native harness's); ``env``: the environment
    (default: leak detection on, nothing else)."""
    corpus.mkdir(parents=True, exist_ok=True)
    for f in seeds.iterdir():
        shutil.copy(f, corpus / f.name)
    args = [str(exe), str(corpus), f"-seed={seed}", "-max_len=512", "-timeout=10",
            "-close_fd_mask=2",
            "-print_final_stats=1", f"-artifact_prefix={corpus.parent}/crash-"]
    args += [f"-runs={runs}"] if runs is not None else [f"-max_total_time={seconds}"]
    proc = subprocess.run(args, capture_output=True, text=True, errors="replace",
                          timeout=timeout,
                          env=env or {"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=1",
                                      "UBSAN_OPTIONS": "print_stacktrace=1",
                                      "PATH": "/usr/bin:/bin"})
    out = proc.stdout + proc.stderr
    m = re.search(r"stat::number_of_executed_units:\s*(\d+)", out)
    findings = len(list(corpus.parent.glob("crash-*")))
    return FuzzRun(proc.returncode, int(m.group(1)) if m else 0, findings, out)


def line_coverage(fmu: Path, corpus: Path, dest: Path) -> float:
    """Line coverage (%) of the FMU's source files when the corpus is replayed by the
    coverage build of the harness (llvm-profdata + llvm-cov report)."""
    exe = compile_harness(fmu, dest, coverage=True)
    return replay_coverage(exe, corpus, dest, source_files(extract(fmu, dest)))


def replay_coverage(exe: Path, corpus: Path, dest: Path, sources: list[Path],
                    env: dict[str, str] | None = None) -> float:
    """Line coverage (%) of ``sources`` when the coverage build ``exe`` of a harness replays
    ``corpus`` (llvm-profdata + llvm-cov report; ``env`` added to the replay's)."""
    raw = dest / "cov.profraw"
    subprocess.run([str(exe), "-runs=0", str(corpus)], capture_output=True, timeout=3600,
                   env={**(env or {}), "LLVM_PROFILE_FILE": str(raw),
                        "ASAN_OPTIONS": "detect_leaks=0", "PATH": "/usr/bin:/bin"})
    data = dest / "cov.profdata"
    subprocess.run(["llvm-profdata", "merge", "-sparse", str(raw), "-o", str(data)], check=True,
                   capture_output=True)
    rep = subprocess.run(["llvm-cov", "report", str(exe), f"-instr-profile={data}",
                          *map(str, sources)], capture_output=True, text=True, check=True).stdout
    total = [ln for ln in rep.splitlines() if ln.startswith("TOTAL")][0].split()
    return float(total[9].rstrip("%"))  # Lines cover: the 10th column of the TOTAL row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--fmus", required=True, help="build_fmus.py --native --fmi 2,3 output")
    ap.add_argument("--out", required=True, help="work folder")
    ap.add_argument("--seconds", type=int, default=120)
    ap.add_argument("--only", default="", help="comma-separated FMU names")
    a = ap.parse_args(argv)
    out = Path(a.out)
    print("| harness | executions | line coverage | findings |")
    print("|---|---|---|---|")
    for sub in ("native", "native-fmi3"):
        for fmu in sorted((Path(a.fmus) / sub).glob("*.fmu")):
            if a.only and fmu.stem not in a.only.split(","):
                continue
            work = out / sub / fmu.stem
            exe = compile_harness(fmu, work)
            run = run_fuzzer(exe, work / "corpus", seconds=a.seconds, timeout=a.seconds + 300)
            cov = line_coverage(fmu, work / "corpus", work / "cov")
            print(f"| {exe.name} | {run.executions} | {cov:.1f} % | {run.findings} |",
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

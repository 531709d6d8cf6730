"""Start-up of the ``cosim`` command and the writing of results, each against a peer in the
same run.

``cases(workdir)`` returns the rows of ``python -m bench --only startup``; run alone with
``python -m bench.startup_cases``.

* ``cosim --help`` and ``cosim validate Reference.fmu`` (a pythonfmu FMU built by
  ``build_fmus.py --only Reference``), each as a subprocess, against ``python -c pass`` and
  ``python -c "import fmpy"``: the commands interleaved, median wall time of ``repeats``
  starts and the processor time of the children (user + system, which a loaded machine does
  not inflate); ratios to both peers;
* writing the paper IT2-AFSTC run (20 s at 1 ms through the native FMUs under this master)
  against running it: the run (``Master.run``), the study's CSV of the run
  (``Trajectory.to_csv``, what ``cosim paper`` writes per run), ``write_run`` of the master's
  result (CSV + npz + JSON, what ``cosim run`` writes), and the previous CSV writer (Python's
  ``repr`` through ``csv.writer``) on the same table; processor times, ratios to the run.
"""

from __future__ import annotations

import csv
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

__all__ = ["cases", "bench_startup", "bench_writing"]

ROOT = Path(__file__).resolve().parents[1]


def _cosim() -> list[str]:
    exe = Path(sys.executable).with_name("cosim")
    return [str(exe)] if exe.is_file() else [sys.executable, "-m", "cosim"]


def _start(cmd: list[str]) -> tuple[float, float]:
    """(wall, processor time of the child) of one start of ``cmd``, in seconds."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=300)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode not in (0, 1):  # validate exits 1 for problems: still a full start
        raise RuntimeError(f"{' '.join(cmd)} failed (rc={proc.returncode}): {proc.stderr[-800:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def _reference_fmu(workdir: Path) -> Path:
    out = Path(workdir) / "fmus"
    fmu = out / "Reference.fmu"
    if not fmu.is_file():
        subprocess.run([sys.executable, str(ROOT / "build_fmus.py"), "--only", "Reference",
                        "--out", str(out)], check=True, capture_output=True, text=True,
                       cwd=ROOT, timeout=900)
    return fmu


def bench_startup(workdir: Path, repeats: int = 7) -> dict[str, Any]:
    """Median wall and processor time of each command's start (seconds) and the ratios."""
    fmu = _reference_fmu(workdir)
    commands = {
        "python -c pass": [sys.executable, "-c", "pass"],
        "python -c 'import fmpy'": [sys.executable, "-c", "import fmpy"],
        "cosim --help": [*_cosim(), "--help"],
        "cosim validate Reference.fmu": [*_cosim(), "validate", str(fmu)],
    }
    walls: dict[str, list[float]] = {k: [] for k in commands}
    cpus: dict[str, list[float]] = {k: [] for k in commands}
    for _ in range(repeats):  # interleaved: every command sees the same machine load
        for name, cmd in commands.items():
            w, c = _start(cmd)
            walls[name].append(w)
            cpus[name].append(c)
    wall = {k: statistics.median(v) for k, v in walls.items()}
    cpu = {k: statistics.median(v) for k, v in cpus.items()}
    out: dict[str, Any] = {"repeats": repeats}
    for k in commands:
        out[f"{k} wall_s"] = round(wall[k], 4)
        out[f"{k} cpu_s"] = round(cpu[k], 4)
    for k in ("cosim --help", "cosim validate Reference.fmu"):
        out[f"{k} / pass (cpu)"] = round(cpu[k] / cpu["python -c pass"], 2)
        out[f"{k} / import fmpy (cpu)"] = round(cpu[k] / cpu["python -c 'import fmpy'"], 2)
    return out


def _old_csv(tr: Any, path: Path) -> None:
    """The writer ``Trajectory.to_csv`` had before (Python's repr through ``csv.writer``)."""
    from cosim.study.inprocess import CSV_COLUMNS

    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS)
        w.writerows([repr(float(v)) for v in row] for row in tr.table().tolist())


def _cpu(fn) -> float:
    c0 = time.process_time()
    fn()
    return time.process_time() - c0


def bench_writing(workdir: Path, t_end: float = 20.0, h: float = 1e-3,
                  repeats: int = 3) -> dict[str, Any]:
    """Processor time of running the paper IT2-AFSTC run and of writing its results."""
    from bench.master_cases import paper_ssp
    from bench.native_host_cases import native_fmu_dir
    from cosim.engine.master import Master
    from cosim.engine.results import write_run
    from cosim.study.paper_fmu import trajectory_from_result

    workdir = Path(workdir)
    ssp = paper_ssp(workdir / "write_native", "IT2-AFSTC", native_fmu_dir(workdir))
    runs, study_csv, run_files, old = [], [], [], []
    for i in range(repeats):
        box: dict[str, Any] = {}

        def run(box=box) -> None:
            box["res"] = Master(ssp, step=h).run(stop_time=t_end)

        runs.append(_cpu(run))
        res = box["res"]
        if not res.ok:
            raise RuntimeError(res.error)
        tr = trajectory_from_result("IT2-AFSTC", res, h, t_end)
        d = workdir / f"write_{i}"
        study_csv.append(_cpu(lambda tr=tr, d=d: tr.to_csv(d / "IT2-AFSTC.csv")))
        run_files.append(_cpu(lambda res=res, d=d: write_run(res, d / "run", "result")))
        old.append(_cpu(lambda tr=tr, d=d: _old_csv(tr, d / "old.csv")))
    r = statistics.median(runs)
    out = {"run_cpu_s": round(r, 4), "rows": len(tr), "study_columns": tr.table().shape[1],
           "run_columns": len(res.data.dtype.names),
           "study_csv_cpu_s": round(statistics.median(study_csv), 4),
           "write_run_cpu_s": round(statistics.median(run_files), 4),
           "previous_csv_writer_cpu_s": round(statistics.median(old), 4), "repeats": repeats}
    out["run / study_csv"] = round(r / out["study_csv_cpu_s"], 2)
    out["run / write_run"] = round(r / out["write_run_cpu_s"], 2)
    out["run / previous_csv_writer"] = round(r / out["previous_csv_writer_cpu_s"], 2)
    out["csv_bytes"] = os.path.getsize(workdir / "write_0" / "IT2-AFSTC.csv")
    return out


def cases(workdir: Path) -> list[dict]:
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    return [{"name": "start: cosim --help, cosim validate vs python, import fmpy",
             **bench_startup(workdir)},
            {"name": "write the paper IT2-AFSTC run (20 s, native FMUs) vs running it",
             **bench_writing(workdir)}]


if __name__ == "__main__":
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        for row in cases(Path(tmp)):
            print(row)

"""fmi-cross-check results for the project's FMUs: ``cosim fmi-cross-check --out DIR``.

Writes, for each FMU, the files the FMI cross-check repository (modelica/fmi-cross-check)
expects of an exporting tool, in its layout
``<DIR>/fmus/2.0/cs/linux64/<Tool>/<version>/<Name>/``: ``<Name>.fmu``, ``<Name>_in.csv`` (the
inputs, where the FMU has inputs), ``<Name>_ref.csv`` (the reference outputs), ``<Name>_ref.opt``
(StartTime, StopTime, StepSize, RelTol) and ``README.md``. ``fmi=3`` (``--fmi 3``) writes the
native FMI 3.0 FMUs (``<fmu_dir>/native-fmi3``, built when missing or stale) under
``<DIR>/fmus/3.0/cs/linux64/...`` (the repository's platform names), with the same signals:
fmpy's repository validator skips FMI 3.0 folders, so each is checked with its
``validate_test_fmu`` (tested).

Where the signals come from: the inputs are those each FMU receives in the paper's loop of the
FMUs with their default parameters (IT2-AFSTC's loop for the arm; each controller's own loop;
Gauss-Seidel under :class:`cosim.engine.master.Master`), sampled at the communication points
t_k = k h, so that ``<Name>_in.csv`` row k holds what the FMU reads at t_k. The reference is
the FMU run alone by fmpy's ``simulate_fmu`` with those inputs (step = output interval = h, in
a child process), which is what an importing tool of the cross-check does; the tests check that
it equals the closed loop's signals exactly.
:func:`fmpy.cross_check.validate_vendor_repo.validate_repo` accepts the folder (tested).
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["TOOL", "write_fmi_cross_check", "add_fmi_cross_check_parser"]

#: Exporting tool name in the repository layout.
TOOL = "it2afstc-fmu"

_LOOP_OF = {"IT2AFSTC": "IT2-AFSTC", "FSTC": "FSTC", "FSMC": "FSMC",
            "TwoLinkArm": "IT2-AFSTC", "Reference": "IT2-AFSTC"}
_COMP_OF = {"IT2AFSTC": "Controller", "FSTC": "Controller", "FSMC": "Controller",
            "TwoLinkArm": "Arm", "Reference": "Reference"}


def _variables(fmu: Path) -> tuple[list[str], list[str]]:
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    real = ("Real", "Float64")
    ins = [v.name for v in md.modelVariables if v.causality == "input" and v.type in real]
    outs = [v.name for v in md.modelVariables if v.causality == "output" and v.type in real]
    return ins, outs


def _write_csv(path: Path, time: np.ndarray, cols: dict[str, np.ndarray]) -> None:
    names = ["time", *cols]
    data = np.column_stack([time, *cols.values()])
    header = ",".join(f'"{n}"' if ("[" in n or "," in n) else n for n in names)
    np.savetxt(path, data, delimiter=",", header=header, comments="", fmt="%.17g")


def _loop_inputs(name: str, fmu: Path, loop: np.ndarray, h: float, n: int
                 ) -> dict[str, np.ndarray]:
    """What the component reads at t_0 .. t_n in its loop (Gauss-Seidel, controller first):
    plant and reference outputs at row k, the controller's u_k at row k + 1."""
    from .paper_ssp import paper_connections

    comp = _COMP_OF[name]
    ins, _ = _variables(fmu)
    src = {c.end_connector: c for c in paper_connections() if c.end_element == comp}
    out = {}
    for var in ins:
        c = src[var]
        col = np.asarray(loop[c.start], float)
        if c.start_element == "Controller":  # sampled data: u_k recorded at t_k+1
            col = np.append(col[1:], col[-1])
        out[var] = col[: n + 1]
    return out


def _simulate_alone(fmu: Path, in_csv: Path | None, outputs: Sequence[str], h: float,
                    t_end: float) -> np.ndarray:
    """fmpy's ``simulate_fmu`` of the FMU alone in a child process; rows at t_0 .. t_N."""
    code = (
        "import json, sys, numpy as np\n"
        "from fmpy import simulate_fmu\n"
        "a = json.loads(sys.argv[1])\n"
        "inp = None\n"
        "if a['in']:\n"
        "    raw = np.genfromtxt(a['in'], delimiter=',', names=True, deletechars='')\n"
        "    inp = raw\n"
        "r = simulate_fmu(a['fmu'], start_time=0.0, stop_time=a['t'], step_size=a['h'],\n"
        "                 output_interval=a['h'], input=inp, output=a['out'])\n"
        "np.save(a['res'], np.column_stack([r[n] for n in ['time'] + a['out']]))\n"
    )
    import tempfile

    with tempfile.TemporaryDirectory(prefix="cosim-fxc-") as d:
        res = Path(d) / "r.npy"
        arg = json.dumps({"fmu": str(fmu), "in": str(in_csv) if in_csv else None, "t": t_end,
                          "h": h, "out": list(outputs), "res": str(res)})
        proc = subprocess.run([sys.executable, "-c", code, arg], capture_output=True,
                              text=True, timeout=600)
        if proc.returncode != 0:
            raise RuntimeError(f"fmpy simulate_fmu of {fmu.name} failed: "
                               + " | ".join(proc.stderr.strip().splitlines()[-3:]))
        return np.load(res)


def write_fmi_cross_check(out_dir: str | Path, fmu_dir: str | Path | None = None,
                          t_end: float = 1.0, h: float = 1e-3,
                          names: Sequence[str] = tuple(_LOOP_OF), fmi: int = 2) -> list[Path]:
    """Write the cross-check folders of ``names`` under ``out_dir`` (see the module docstring).

    Parameters
    ----------
    out_dir : path
        The vendor repository root (``fmus/2.0/cs/linux64/...`` is created inside).
    fmu_dir : path, optional
        Where the FMUs are (default ``<checkout>/dist``; missing or stale ones are built).
    t_end, h : float
        Horizon and communication step of the reference (1 s at 1 ms keeps every CSV under
        the repository's 1 MB limit).
    names : sequence of str
        FMUs to export (default the five standard FMUs).
    fmi : {2, 3}
        2: the pythonfmu FMUs of ``fmu_dir``; 3: the native FMI 3.0 FMUs of
        ``<fmu_dir>/native-fmi3`` (``fmus/3.0/cs/linux64/...``).

    Returns
    -------
    list of Path
        The model folders written.
    """
    import shutil

    from .. import __version__
    from ..engine.master import Master
    from .experiments import study_options
    from .paper_fmu import PAPER_FMU, load_build_script
    from .paper_ssp import write_paper_ssp

    if fmi not in (2, 3):
        raise ValueError(f"fmi = {fmi!r}: 2 or 3")
    t_end, _ = study_options(t_end, None, h)
    unknown = [n for n in names if n not in _LOOP_OF]
    if unknown:
        raise ValueError(f"FMU {unknown[0]!r}: known FMUs are {', '.join(_LOOP_OF)}")
    out = Path(out_dir)
    fmus = Path(fmu_dir) if fmu_dir is not None else Path(__file__).resolve().parents[2] / "dist"
    needed = sorted(set(names) | {"TwoLinkArm", "Reference"}
                    | {PAPER_FMU[_LOOP_OF[n]] for n in names})
    load_build_script().ensure_built(fmus, needed)
    if fmi == 3:
        from fmu_export.native_cache import ensure_native_built

        ensure_native_built(fmus, needed, fmi_version=3)
        fmus = fmus / "native-fmi3"
    n = round(t_end / h)
    loops: dict[str, Any] = {}
    written = []
    for name in names:
        loop_name = _LOOP_OF[name]
        if loop_name not in loops:
            work = out / ".loops"
            work.mkdir(parents=True, exist_ok=True)
            ctrl = PAPER_FMU[loop_name]
            ssp = write_paper_ssp(work / f"{ctrl}.ssp", fmus / f"{ctrl}.fmu",
                                  fmus / "TwoLinkArm.fmu", fmus / "Reference.fmu",
                                  stop_time=t_end, complete=False)  # the FMUs' defaults
            res = Master(ssp, step=h).run(stop_time=t_end)
            if not res.ok:
                raise RuntimeError(f"the {loop_name} loop failed: {res.error}")
            loops[loop_name] = res.data
        data = loops[loop_name]
        fmu = fmus / f"{name}.fmu"
        model_dir = out / "fmus" / f"{fmi}.0" / "cs" / "linux64" / TOOL / __version__ / name
        model_dir.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(fmu, model_dir / f"{name}.fmu")
        time = np.arange(n + 1) * h
        ins, outs = _variables(fmu)
        in_csv = None
        if ins:
            in_csv = model_dir / f"{name}_in.csv"
            _write_csv(in_csv, time, _loop_inputs(name, fmu, data, h, n))
        ref = _simulate_alone(model_dir / f"{name}.fmu", in_csv, outs, h, t_end)
        _write_csv(model_dir / f"{name}_ref.csv", ref[:, 0],
                   {o: ref[:, i + 1] for i, o in enumerate(outs)})
        (model_dir / f"{name}_ref.opt").write_text(
            f"StartTime,0.0\nStopTime,{t_end!r}\nStepSize,{h!r}\nRelTol,1e-06\n")
        (model_dir / "README.md").write_text(_readme(name, loop_name, ins, t_end, h, fmi))
        written.append(model_dir)
    shutil.rmtree(out / ".loops", ignore_errors=True)
    return written


def _readme(name: str, loop: str, ins: Sequence[str], t_end: float, h: float,
            fmi: int = 2) -> str:
    src = (f"`{name}_in.csv` holds the inputs {name} receives in the paper's {loop} loop "
           "(the FMUs' default parameters; Gauss-Seidel: controller, arm, reference), row k = the "
           "values read at t_k = k h. "
           if ins else f"{name} has no inputs. ")
    kind = (f"Exported by {TOOL} (pythonfmu 0.7 slaves; `python build_fmus.py`). FMI 2.0 "
            f"co-simulation, linux64. The FMU embeds no interpreter: the host process must run "
            f"CPython 3.11 with numpy (see the project README, \"What a tool user's machine "
            f"needs\").\n\n" if fmi == 2 else
            f"Exported by {TOOL} (native C99 FMU; `python build_fmus.py --native --fmi 3`). "
            f"FMI 3.0 co-simulation, binaries x86_64-linux and x86_64-windows, sources "
            f"included (`sources/buildDescription.xml`); nothing is needed on the host.\n\n")
    return (
        f"# {name}\n\n"
        + kind +
        f"{src}`{name}_ref.csv` is the FMU run alone with its default parameters and those "
        f"inputs by fmpy's `simulate_fmu` (fixed communication step {h:g} s = output "
        f"interval, {t_end:g} s). Sampled-data outputs (controllers' `u`, `s`, `e`, gains) "
        f"change in doStep only: the row at t_k+1 holds the value computed from the inputs "
        f"at t_k. The run uses the FMUs' default parameters, so the TwoLinkArm is the "
        f"Lagrangian plant (`coriolis_paper = false`); the paper's runs set it to true.\n"
    )


def add_fmi_cross_check_parser(subparsers: Any):
    """Register ``cosim fmi-cross-check --out DIR [--fmu-dir DIR] [--t-end T] [--only NAME...]
    [--fmi 2|3]``."""
    p = subparsers.add_parser("fmi-cross-check",
                              help="write fmi-cross-check results (ref/in CSVs, opt, README)")
    p.add_argument("--out", required=True, help="vendor repository folder to write into")
    p.add_argument("--fmu-dir", default=None, help="folder of the FMUs (default dist/)")
    p.add_argument("--t-end", type=float, default=1.0, help="reference horizon (s), default 1")
    p.add_argument("--only", nargs="+", default=None, choices=list(_LOOP_OF))
    p.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                   help="2: the pythonfmu FMUs; 3: the native FMI 3.0 FMUs (fmus/3.0/cs/...)")

    def handler(args) -> int:
        try:
            dirs = write_fmi_cross_check(args.out, args.fmu_dir, t_end=args.t_end,
                                         names=args.only or tuple(_LOOP_OF), fmi=args.fmi)
        except ValueError as exc:
            print(f"cosim fmi-cross-check: error: {exc}", file=sys.stderr)
            return 2
        for d in dirs:
            print(d)
        return 0

    p.set_defaults(func=handler)
    return p

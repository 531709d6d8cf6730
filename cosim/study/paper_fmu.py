"""The paper's study through the FMUs: the default job of ``cosim paper``.

Builds the FMUs that are missing or stale (their recorded source hash differs from the
sources'), writes the paper loop as SSP files next to the results, runs the five runs of
DESIGN.md section 3 under :class:`cosim.master.Master` and writes the same ``metrics.json``,
CSVs, figures and ``report.md`` as the in-process runner (:mod:`cosim.study.experiments`), plus
``steps_per_s`` per run. ``native=True`` (``cosim paper --native``) runs the same study through
the native (C) FMI 2.0 FMUs of ``<fmu_dir>/native/``, built there when missing or stale;
``fmi=3`` (``cosim paper --native --fmi 3``) through the native FMI 3.0 FMUs of
``<fmu_dir>/native-fmi3/``.
"""

from __future__ import annotations

import importlib.util
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..engine.master import Master
from ..engine.results import sample_aligned
from .experiments import PAPER_RUNS, PaperRun, study_options, write_paper_results
from .inprocess import Trajectory
from .paper_ssp import write_paper_ssp

__all__ = ["PAPER_FMU", "load_build_script", "paper_parameters", "run_paper_through_fmus",
           "trajectory_from_result", "write_run_ssp"]

#: Run name -> controller FMU (the high-gain runs reuse the baselines with other gains).
#: The presets beyond the paper have FMUs of their own (their parameters' start values).
PAPER_FMU = {"IT2-AFSTC": "IT2AFSTC", "FSTC": "FSTC", "FSMC": "FSMC", "FSTC-high": "FSTC",
             "FSMC-high": "FSMC", "IT2-AFSTC-smooth": "IT2AFSTCsmooth",
             "IT2-AFSTC-smooth-noise": "IT2AFSTCsmoothnoise",
             "IT2-AFSTC-robust-G": "IT2AFSTCrobustG"}

_ROOT = Path(__file__).resolve().parents[2]


def load_build_script():
    """Import the checkout's ``build_fmus.py`` (the FMUs ship the checkout's sources)."""
    path = _ROOT / "build_fmus.py"
    if not path.is_file():
        raise FileNotFoundError(
            f"build_fmus.py not found next to the cosim package ({path}); run from a source "
            "checkout or pass --fmu-dir with built FMUs")
    spec = importlib.util.spec_from_file_location("build_fmus", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def paper_parameters(run: PaperRun) -> dict[str, Any]:
    """FMU parameters of one run: the plant (every ArmParams field: masses, lengths, mass
    variation, disturbance, Coriolis form), integrator and start state, and
    every parameter of the controller from the run's configuration (gains, adaptation rates,
    G-hat0, universes), so that an SSP carrying them reproduces the run in any host."""
    cfg = run.controller_config()
    arm = run.arm_params().to_dict()  # the paper's plant (the FMU's defaults: the nominal arm)
    params: dict[str, Any] = {
        "Arm.coriolis_paper": arm.pop("coriolis") == "paper",
        **{f"Arm.{k}": v for k, v in arm.items() if not isinstance(v, list)},
        **{f"Arm.{k}[{i + 1}]": x for k, v in arm.items() if isinstance(v, list)
           for i, x in enumerate(v)},
        "Arm.integrator": run.integrator,
        "Arm.q0[1]": run.x0[0], "Arm.q0[2]": run.x0[1],
        "Arm.dq0[1]": run.x0[2], "Arm.dq0[2]": run.x0[3],
    }
    if run.substep is not None:
        params["Arm.substep"] = run.substep
    p = cfg.p
    for i in range(p):
        params[f"Controller.lambda[{i + 1}]"] = float(cfg.lam[i])
        params[f"Controller.gamma_f[{i + 1}]"] = float(cfg.gamma_f[i])
        for j in range(cfg.k):
            params[f"Controller.gamma_g[{i + 1},{j + 1}]"] = float(cfg.gamma_g[i][j])
            params[f"Controller.G_hat0[{i + 1},{j + 1}]"] = float(cfg.g_hat0[i][j])
    gains = {"fuzzy_super_twisting": ("gamma_a", "gamma_b"), "super_twisting": ("alpha", "beta"),
             "sign": ("mu",)}.get(cfg.reaching, ())
    for field in gains:
        for i, v in enumerate(getattr(cfg, field)):
            params[f"Controller.{field}[{i + 1}]"] = float(v)
    params["Controller.q_range"] = float(cfg.state_radius[0])
    params["Controller.dq_range"] = float(cfg.state_radius[p])
    params["Controller.s_range"] = float(cfg.s_radius[0])
    return params


def write_run_ssp(out_dir: str | Path, run: PaperRun, fmu_dir: str | Path,
                  t_end: float = 20.0) -> Path:
    """Write ``<out_dir>/paper_<run>.ssp``: the run's loop with every parameter of the run
    (:func:`paper_parameters` over the FMUs' start values) in per-component sets all named
    ``run`` (libcosim and ecos apply them; see :func:`write_paper_ssp`), so that ``cosim run``
    on it (Gauss-Seidel) is the run, and a Jacobi host (libcosim, ecos) is ``cosim paper
    --algorithm jacobi``."""
    fmus = Path(fmu_dir)
    ssp = Path(out_dir) / f"paper_{run.name}.ssp"
    write_paper_ssp(ssp, fmus / f"{PAPER_FMU[run.name]}.fmu", fmus / "TwoLinkArm.fmu",
                    fmus / "Reference.fmu", parameters=paper_parameters(run), stop_time=t_end,
                    name=f"Paper_{run.name.replace('-', '_')}")
    return ssp


def trajectory_from_result(name: str, result, h: float, t_end: float,
                           meta: dict | None = None) -> Trajectory:
    """A :class:`~cosim.study.inprocess.Trajectory` (row k: x(t_k), x_d(t_k), u_k) from a master
    run."""
    a = sample_aligned(result.data)

    def cols(prefix: str, var: str) -> np.ndarray:
        return np.column_stack([a[f"{prefix}.{var}[{i}]"] for i in (1, 2)])

    return Trajectory(
        name=name, h=h, time=np.arange(len(a)) * h,
        q=cols("Arm", "q"), dq=cols("Arm", "dq"),
        q_ref=cols("Reference", "q_ref"), dq_ref=cols("Reference", "dq_ref"),
        ddq_ref=cols("Reference", "ddq_ref"),
        e=cols("Controller", "e"), s=cols("Controller", "s"), u=cols("Controller", "u"),
        gain_a=cols("Controller", "gain_a"), gain_b=cols("Controller", "gain_b"),
        sigma_min_G=np.asarray(a["Controller.sigma_min_G"], float),
        status="ok" if result.ok else "failed", error=result.error, wall_s=result.wall_s,
        t_end=t_end, meta=meta or {},
    )


def run_paper_through_fmus(
    out_dir: str | Path,
    t_end: float = 20.0,
    *,
    ss_start: float | None = None,
    runs: Sequence[PaperRun] = PAPER_RUNS,
    fmu_dir: str | Path | None = None,
    algorithm: str = "gauss-seidel",
    figures: bool = True,
    csv: bool = True,
    progress: Callable[[str], None] | None = None,
    native: bool = False,
    fmi: int = 2,
    runner: Callable[..., Any] | None = None,
) -> dict[str, Any]:
    """Run the paper's study through the FMUs and write its results into ``out_dir``.

    Parameters
    ----------
    out_dir : path
        Output folder (created): metrics.json, CSVs, figures, report.md and the SSP files.
    t_end, ss_start, runs, figures, csv, progress
        As for :func:`cosim.study.experiments.run_paper_in_process`.
    fmu_dir : path, optional
        Where the FMUs are (default ``<checkout>/dist``); missing or stale ones are built there.
    algorithm : ``"gauss-seidel"`` (controller, plant, reference: no added delay) or
        ``"jacobi"`` (one sample of delay on u, as libcosim).
    native : bool
        Run the native (C) FMI 2.0 FMUs of ``<fmu_dir>/native/`` instead; missing or stale
        ones are built there (:func:`fmu_export.native_cache.ensure_native_built`, against the
        pythonfmu FMUs of ``fmu_dir``, which are kept fresh first: they are the contract).
    fmi : {2, 3}
        With ``native``: the FMI version of the native FMUs (3: ``<fmu_dir>/native-fmi3/``).
    runner : callable, optional
        ``runner(ssp, master_args, run_args) -> RunResult`` runs one co-simulation (default:
        in this process); ``cosim paper`` passes :func:`cosim.engine.isolate.run_isolated`.

    Returns
    -------
    dict
        As :func:`~cosim.study.experiments.run_paper_in_process`, plus ``"ssp"`` (run -> SSP path)
        and ``"rebuilt"`` (the FMUs built by this call).
    """
    if fmi not in (2, 3) or (fmi == 3 and not native):
        raise ValueError(f"fmi = {fmi!r}: 2, or 3 with native=True (the FMI 3.0 FMUs are "
                         "native)")
    t_end, ss_start = study_options(t_end, ss_start, min(r.h for r in runs))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fmus = Path(fmu_dir) if fmu_dir is not None else _ROOT / "dist"
    names = sorted({PAPER_FMU[r.name] for r in runs} | {"TwoLinkArm", "Reference"})
    rebuilt = load_build_script().ensure_built(fmus, names)
    kind = "FMUs"
    if native:
        from fmu_export.native_cache import ensure_native_built

        rebuilt += ensure_native_built(fmus, names, fmi_version=fmi)
        fmus = fmus / ("native" if fmi == 2 else "native-fmi3")
        kind = "native FMUs" if fmi == 2 else "native FMI 3.0 FMUs"
    if progress is not None and rebuilt:
        progress("built " + ", ".join(f"{p.parent.name}/{p.name}"
                                      if p.parent.name.startswith("native") else p.name
                                      for p in rebuilt))
    ssp_files: dict[str, Path] = {}
    trajs: dict[str, Trajectory] = {}
    steps_per_s: dict[str, float] = {}
    for run in runs:
        fmu = PAPER_FMU[run.name]
        ssp = write_run_ssp(out, run, fmus, t_end)
        ssp_files[run.name] = ssp
        if progress is not None:
            progress(f"running {run.name} through {fmus.name}/{fmu}.fmu ({t_end:g} s, "
                     f"{algorithm})")
        t0 = time.perf_counter()
        master_args = {"step": run.h, "algorithm": algorithm}
        run_args = {"stop_time": t_end, "quiet": progress is None}
        result = (runner(ssp, master_args, run_args) if runner is not None
                  else Master(ssp, **master_args).run(**run_args))
        wall = time.perf_counter() - t0
        tr = trajectory_from_result(run.name, result, run.h, t_end,
                                    {"coriolis": run.coriolis, "integrator": run.integrator,
                                     "substep": run.substep,
                                     "x0": list(run.x0), "algorithm": algorithm,
                                     "ssp": ssp.name, "native": native, "fmi": fmi})
        tr.wall_s = wall
        trajs[run.name] = tr
        steps_per_s[run.name] = result.steps / result.wall_s if result.wall_s > 0 else 0.0
    res = write_paper_results(out, trajs, t_end=t_end, ss_start=ss_start, runs=runs,
                              figures=figures, csv=csv,
                              extra_metrics={n: {"steps_per_s": v} for n, v in
                                             steps_per_s.items()},
                              settings_extra={"co-simulation": f"{kind} under cosim.master "
                                                               f"({algorithm})"})
    res["ssp"] = ssp_files
    res["rebuilt"] = rebuilt
    return res

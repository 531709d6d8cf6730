"""The paper's experiment (section 5.2, Figs 7-22): five runs, metrics, figures, report.

``PAPER_RUNS`` are the five runs of DESIGN.md section 3: IT2-AFSTC, FSTC, FSMC (Table 1) and the
high-gain baselines FSTC-high, FSMC-high (Figs 17-22), on the *printed* plant
(``coriolis="paper"``), ``h = 1 ms``, 20 s.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fmu_plant.arm import INTEGRATORS, ArmParams

from .inprocess import Trajectory, run_closed_loop

__all__ = [
    "BEYOND_PAPER_RUNS",
    "PAPER_RUNS",
    "PaperRun",
    "check_preset_targets",
    "is_beyond_paper",
    "check_paper_claims",
    "default_ss_start",
    "study_options",
    "run_paper_in_process",
    "run_paper_trajectories",
    "write_paper_results",
]


@dataclass(frozen=True)
class PaperRun:
    """One run of the paper experiment."""

    name: str                      # paper_config name (also the run's name)
    coriolis: str = "paper"        # the printed plant
    h: float = 1e-3
    t_end: float = 20.0
    x0: tuple[float, float, float, float] = (1.2, 0.4, 0.0, 0.0)
    substep: float | None = None   # the integrator's default
    integrator: str = "dp5"

    def controller_config(self):
        """``fmu_controller.controllers.paper_config(self.name)``."""
        from fmu_controller.controllers import paper_config

        return paper_config(self.name)

    def arm_params(self) -> ArmParams:
        """Paper plant parameters with this run's Coriolis form."""
        return ArmParams(coriolis=self.coriolis)


PAPER_RUNS: tuple[PaperRun, ...] = tuple(
    PaperRun(n) for n in ("IT2-AFSTC", "FSTC", "FSMC", "FSTC-high", "FSMC-high")
)


#: The presets beyond the paper (issue 13: this project's, not the paper's), run on the same plant
#: and reported apart from the paper's runs (``cosim paper --presets``).
BEYOND_PAPER_RUNS: tuple[PaperRun, ...] = tuple(
    PaperRun(n) for n in ("IT2-AFSTC-smooth", "IT2-AFSTC-smooth-noise", "IT2-AFSTC-robust-G")
)


def is_beyond_paper(name: str) -> bool:
    """True for the runs of :data:`BEYOND_PAPER_RUNS`."""
    return any(r.name == name for r in BEYOND_PAPER_RUNS)


#: Tracking ratio each preset targets on the paper run (issue 13): 5x; the noise preset trades
#: tracking for noise tolerance, its target (under 1e-3 rad/s velocity noise) is 3x.
PRESET_TRACK_RATIO = {"IT2-AFSTC-smooth": 5.0, "IT2-AFSTC-smooth-noise": 3.0,
                      "IT2-AFSTC-robust-G": 5.0}


def check_preset_targets(metrics: Mapping[str, Mapping[str, Any]]
                         ) -> list[tuple[str, bool, str]]:
    """The issue-13 target of each preset run present in ``metrics`` (beyond the paper):
    ``rms_e_ss <= FSTC / r`` (``r`` of :data:`PRESET_TRACK_RATIO`) and ``chattering_ss``,
    ``tv_u_per_s_ss <= FSTC``, both joints. Returns ``(claim, holds, numbers)`` triples."""
    out = []
    f = metrics.get("FSTC")
    for run in BEYOND_PAPER_RUNS:
        m = metrics.get(run.name)
        if m is None:
            continue
        track_ratio = PRESET_TRACK_RATIO[run.name]
        claim = (f"{run.name} (beyond the paper): rms_e_ss <= FSTC/{track_ratio:g}, "
                 "chattering_ss and tv_u_per_s_ss <= FSTC (both joints)")
        keys = ("rms_e_ss", "chattering_ss", "tv_u_per_s_ss")
        if (f is None or m.get("status", "ok") != "ok" or f.get("status", "ok") != "ok"
                or not all(k in m and k in f for k in keys)):
            out.append((claim, False, "missing or failed run"))
            continue
        tx = [b / a if a > 0 else math.inf for a, b in zip(m["rms_e_ss"], f["rms_e_ss"])]
        ch = [a / b if b > 0 else math.inf for a, b in zip(m["chattering_ss"],
                                                           f["chattering_ss"])]
        tv = [a / b if b > 0 else math.inf for a, b in zip(m["tv_u_per_s_ss"],
                                                           f["tv_u_per_s_ss"])]
        holds = min(tx) >= track_ratio and max(ch) <= 1 and max(tv) <= 1
        out.append((claim, holds, "tracks x FSTC " + ", ".join(f"{v:.3g}" for v in tx)
                    + "; chattering / FSTC " + ", ".join(f"{v:.3g}" for v in ch)
                    + "; TV / FSTC " + ", ".join(f"{v:.3g}" for v in tv)))
    return out
def default_ss_start(t_end: float) -> float:
    """The steady-state window's default start: the paper's 5 s, or ``t_end / 4`` when the run
    is shorter than 20 s (``min(5, t_end / 4)``: a 2 s run measures its steady state over
    [0.5, 2] s)."""
    return min(5.0, t_end / 4.0)


def study_options(t_end: float, ss_start: float | None,
                  h: float = 1e-3) -> tuple[float, float]:
    """Check the study's horizon and steady-state start before any run; ``(t_end, ss_start)``
    with the default start (:func:`default_ss_start`) filled in.

    Raises
    ------
    ValueError
        ``t_end`` not a positive whole number of periods ``h``, or ``ss_start`` outside
        ``[0, t_end - 2 h]`` (the window needs two samples), naming the option and its range.
    """
    if not (isinstance(t_end, (int, float)) and math.isfinite(t_end) and t_end > 0):
        raise ValueError(f"--t-end {t_end!r}: must be a finite time > 0 s")
    n = round(t_end / h)
    if n < 2 or abs(n * h - t_end) > 1e-9 * max(1.0, t_end):
        raise ValueError(f"--t-end {t_end!r}: must be a whole number (>= 2) of periods h = {h} s")
    if ss_start is None:
        ss_start = default_ss_start(t_end)
    if not (math.isfinite(ss_start) and 0.0 <= ss_start <= t_end - 2 * h):
        raise ValueError(f"--ss-start {ss_start!r}: must be in [0, t_end - 2 h] = "
                         f"[0, {t_end - 2 * h:g}] s for --t-end {t_end:g}")
    return float(t_end), float(ss_start)


def run_paper_trajectories(
    t_end: float = 20.0,
    runs: Sequence[PaperRun] = PAPER_RUNS,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Trajectory]:
    """Run the paper's runs in-process (each over ``[0, t_end]``); name -> Trajectory."""
    out: dict[str, Trajectory] = {}
    for run in runs:
        if progress is not None:
            progress(f"running {run.name} ({t_end:g} s)")
        out[run.name] = run_closed_loop(
            run.controller_config(), run.arm_params(), None, h=run.h, t_end=t_end, x0=run.x0,
            substep=run.substep, integrator=run.integrator,
        )
    return out


def _both(vals_a: Sequence[float], vals_b: Sequence[float], op) -> bool:
    return all(op(a, b) for a, b in zip(vals_a, vals_b, strict=True))


def check_paper_claims(metrics: Mapping[str, Mapping[str, Any]],
                       chatter_ratio: float = 5.0) -> list[tuple[str, bool, str]]:
    """The paper's qualitative claims (DESIGN.md section 3), checked per joint on the metrics.

    Returns ``(claim, holds, numbers)`` triples; a claim whose runs are missing or failed is
    reported as not holding.

    1. IT2-AFSTC has the lowest steady-state RMS error of all five runs, on both joints.
    2. FSTC tracks better than FSMC (rms_e_ss), both joints.
    3. Larger gains improve tracking: FSTC-high < FSTC and FSMC-high < FSMC (rms_e_ss), both
       joints.
    4. FSMC chatters far more than FSTC: tv_u_per_s_ss of FSMC >= ``chatter_ratio`` x FSTC's,
       both joints.
    """
    def get(name: str, key: str):
        m = metrics.get(name)
        if m is None or m.get("status", "ok") != "ok" or key not in m:
            return None
        return m[key]

    def fmt(v) -> str:
        return "missing" if v is None else "[" + ", ".join(f"{x:.4g}" for x in v) + "]"

    claims = []
    it2 = get("IT2-AFSTC", "rms_e_ss")
    others = {n: get(n, "rms_e_ss") for n in ("FSTC", "FSMC", "FSTC-high", "FSMC-high")}
    holds = it2 is not None and all(
        v is not None and _both(it2, v, lambda a, b: a < b) for v in others.values())
    claims.append((
        "IT2-AFSTC has the lowest rms_e_ss (both joints)", holds,
        f"IT2-AFSTC {fmt(it2)}; " + "; ".join(f"{n} {fmt(v)}" for n, v in others.items()),
    ))
    a, b = get("FSTC", "rms_e_ss"), get("FSMC", "rms_e_ss")
    claims.append((
        "FSTC tracks better than FSMC (rms_e_ss, both joints)",
        a is not None and b is not None and _both(a, b, lambda x, y: x < y),
        f"FSTC {fmt(a)}; FSMC {fmt(b)}",
    ))
    for base in ("FSTC", "FSMC"):
        lo, hi = get(base, "rms_e_ss"), get(base + "-high", "rms_e_ss")
        claims.append((
            f"{base}-high tracks better than {base} (rms_e_ss, both joints)",
            lo is not None and hi is not None and _both(hi, lo, lambda x, y: x < y),
            f"{base}-high {fmt(hi)}; {base} {fmt(lo)}",
        ))
    a, b = get("FSTC", "tv_u_per_s_ss"), get("FSMC", "tv_u_per_s_ss")
    ratio = None if a is None or b is None else [
        (y / x if x > 0 else math.inf) for x, y in zip(a, b, strict=True)]
    claims.append((
        f"FSMC chatters far more than FSTC (tv_u_per_s_ss ratio >= {chatter_ratio:g}, both "
        "joints)",
        ratio is not None and all(r >= chatter_ratio for r in ratio),
        f"FSMC {fmt(b)}; FSTC {fmt(a)}; ratio {fmt(ratio)}",
    ))
    return claims


def run_paper_in_process(
    out_dir: str | Path,
    t_end: float = 20.0,
    *,
    ss_start: float | None = None,
    runs: Sequence[PaperRun] = PAPER_RUNS,
    figures: bool = True,
    csv: bool = True,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run the paper experiment in-process and write its results into ``out_dir``.

    Writes ``metrics.json`` (run name -> metric lists of :func:`cosim.metrics.compute_metrics`
    plus ``wall_s``, ``status``, ``error``, ``rows``), one ``<run>.csv`` per run (DESIGN.md
    section 3 columns), ``fig07_e1.png`` ... ``fig22_u2_FSMC-high.png`` and ``report.md``.

    Parameters
    ----------
    out_dir : path
        Output folder (created).
    t_end : float
        Length of every run (s); the paper: 20.
    ss_start : float
        Start of the steady-state window (s), samples with ``t_k >= ss_start``; the paper
        analysis uses 5; default :func:`default_ss_start` (checked by :func:`study_options`
        before the first run).
    runs : sequence of PaperRun
        Default :data:`PAPER_RUNS`.
    figures, csv : bool
        Write the PNG figures / the CSV trajectories.
    progress : callable(str), optional
        Receives a line per run.

    Returns
    -------
    dict
        ``{"metrics": {...}, "claims": [(claim, holds, numbers), ...], "report": Path,
        "metrics_json": Path, "csv": {name: Path}, "figures": [(Path, caption), ...]}``
    """
    t_end, ss_start = study_options(t_end, ss_start, min(r.h for r in runs))
    trajs = run_paper_trajectories(t_end=t_end, runs=runs, progress=progress)
    return write_paper_results(out_dir, trajs, t_end=t_end, ss_start=ss_start, runs=runs,
                               figures=figures, csv=csv,
                               settings_extra={"co-simulation": "in-process (no FMI)"})


def write_paper_results(
    out_dir: str | Path,
    trajs: Mapping[str, Trajectory],
    *,
    t_end: float,
    ss_start: float = 5.0,
    runs: Sequence[PaperRun] = PAPER_RUNS,
    figures: bool = True,
    csv: bool = True,
    extra_metrics: Mapping[str, Mapping[str, Any]] | None = None,
    settings_extra: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Metrics, CSVs, figures and report of the paper runs ``trajs`` (name -> Trajectory).

    Shared by the in-process runner and the FMU co-simulation (:mod:`cosim.study.paper_fmu`),
    so both write the same files. ``extra_metrics`` adds keys per run to ``metrics.json``.
    """
    if not ss_start < t_end:
        raise ValueError(f"ss_start must be < t_end = {t_end} (range [0, t_end)), got {ss_start}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    metrics: dict[str, dict[str, Any]] = {}
    csv_files: dict[str, Path] = {}
    for name, tr in trajs.items():
        m: dict[str, Any] = {}
        if len(tr) >= 2 and tr.time[-1] >= ss_start + tr.h:
            m.update(tr.metrics(ss_start))
        m["wall_s"] = tr.wall_s
        m.update((extra_metrics or {}).get(name, {}))
        m["status"] = tr.status
        m["error"] = tr.error
        m["rows"] = len(tr)
        metrics[name] = m
        if csv:
            csv_files[name] = tr.to_csv(out / f"{name}.csv")
    metrics_path = out / "metrics.json"
    metrics_path.write_text(json.dumps(metrics, indent=2, allow_nan=True))
    paper_metrics = {n: m for n, m in metrics.items() if not is_beyond_paper(n)}
    beyond = {n: m for n, m in metrics.items() if is_beyond_paper(n)}
    claims = check_paper_claims(paper_metrics)
    preset_claims = check_preset_targets(metrics)
    figs = []
    if figures:
        from .plots import plot_paper_figures

        figs = plot_paper_figures({n: tr for n, tr in trajs.items() if not is_beyond_paper(n)},
                                  out)
    from .report import write_report

    r0 = runs[0] if runs else PAPER_RUNS[0]
    settings = {
        "runs": ", ".join(r.name for r in runs),
        "plant": f"two-link arm, eqs 30-32, coriolis={r0.coriolis!r} (printed form), mass "
                 "variation and disturbance of section 5.2",
        "control period h (s)": r0.h,
        "plant integrator": f"{r0.integrator}, largest step "
                            f"{r0.substep or INTEGRATORS[r0.integrator][1]} s",
        "t_end (s)": t_end,
        "steady state from (s)": ss_start,
        "x0": list(r0.x0),
        "reference": "q_d = [sin t, cos t]",
        **(settings_extra or {}),
    }
    report = write_report(out / "report.md", paper_metrics, figs, settings, claims, csv_files,
                          beyond=beyond, beyond_claims=preset_claims)
    return {
        "metrics": metrics,
        "claims": claims,
        "preset_claims": preset_claims,
        "report": report,
        "metrics_json": metrics_path,
        "csv": csv_files,
        "figures": figs,
    }

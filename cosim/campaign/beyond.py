"""Beyond the paper (issue 13): the presets against FSTC and IT2-AFSTC, in-process.

Every run is the paper's loop (printed plant, ``h = 1 ms``) through
:func:`cosim.study.inprocess.run_closed_loop`, optionally with a :class:`fmu_plant.sensor.Sensor`
(Gaussian velocity noise of a given std, seeded per run) and with the initial G-hat of the
controller scaled. Three studies:

* ``noise``: the paper run at several velocity-noise levels;
* ``gscale``: the paper run from initial G-hats scaled by 0.05 .. 100;
* ``widened``: the draws of a campaign spec (default ``cosim/specs/widened_uncertainty.toml``:
  masses, disturbance scale, initial angles), paired across controllers, at each noise level.

Per run: ``bounded`` (reached ``t_end`` and ``max_e_ss < 1`` rad on both joints), the metrics of
:func:`cosim.study.metrics.compute_metrics`, and against FSTC on the same draw, noise level and seed
(FSTC with the paper's G-hat): ``better5_smoother`` = ``rms_e_ss <= FSTC / 5`` and
``chattering_ss <= FSTC`` and ``tv_u_per_s_ss <= FSTC`` on both joints.

``python -m cosim.campaign.beyond --out DIR [--study noise gscale widened] [--samples 30]
[--t-end 20] [--workers 2]`` writes ``beyond.json``, ``beyond.md`` and, for ``widened``, one
tracking-vs-chattering figure per noise level.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

__all__ = [
    "CONTROLLERS",
    "evaluate",
    "widened_draws",
    "run_study",
    "compare_to_fstc",
    "write_tables",
    "main",
]

#: The controllers compared: the paper's two and the presets (beyond the paper).
CONTROLLERS = ("FSTC", "IT2-AFSTC", "IT2-AFSTC-smooth", "IT2-AFSTC-smooth-noise",
               "IT2-AFSTC-robust-G")
NOISE_LEVELS = (0.0, 1e-4, 3e-4, 1e-3, 3e-3)
G_SCALES = (0.05, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0)
_KEYS = ("rms_e_ss", "max_e_ss", "chattering_ss", "tv_u_per_s_ss")
_BOUND_RAD = 1.0


def evaluate(job: dict[str, Any]) -> dict[str, Any]:
    """One run: ``job`` has ``controller``, and optionally ``noise`` (velocity std, rad/s),
    ``seed``, ``g_scale``, ``arm`` (ArmParams fields), ``x0``, ``t_end``, ``ss_start``, ``draw``.

    Returns the job with ``bounded``, ``status``, ``error`` and the metrics of
    :data:`_KEYS` (per joint lists; absent when the run failed early).
    """
    from fmu_controller.config import paper_config
    from fmu_plant.arm import ArmParams
    from fmu_plant.sensor import SensorParams

    from ..study.inprocess import run_closed_loop

    cfg = paper_config(job["controller"])
    scale = float(job.get("g_scale", 1.0))
    if scale != 1.0:
        cfg = cfg.replace(g_hat0=tuple(tuple(scale * g for g in row) for row in cfg.g_hat0))
    noise = float(job.get("noise", 0.0))
    sensor = SensorParams.velocity_noise(noise, seed=int(job.get("seed", 0))) if noise else None
    arm = ArmParams(coriolis="paper", **dict(job.get("arm", {})))
    t_end, ss = float(job.get("t_end", 20.0)), float(job.get("ss_start", 5.0))
    tr = run_closed_loop(cfg, arm, h=1e-3, t_end=t_end, x0=tuple(job.get("x0", (1.2, 0.4, 0, 0))),
                         sensor=sensor)
    out = dict(job, status=tr.status, error=tr.error, bounded=False)
    if tr.ok:
        m = tr.metrics(ss)
        out.update({k: m[k] for k in _KEYS})
        out["bounded"] = all(v < _BOUND_RAD for v in m["max_e_ss"]) and all(
            math.isfinite(v) for v in m["chattering_ss"])
    return out


def widened_draws(spec_path: str | Path, samples: int | None = None) -> list[dict[str, Any]]:
    """The arm parameters and initial state of each draw of a paper-loop campaign spec
    (the ``Arm.*`` parameters of :func:`cosim.campaign.spec.expand_runs`, first controller)."""
    import dataclasses

    from .spec import expand_runs, load_spec

    spec = load_spec(spec_path)
    if samples is not None:
        spec = dataclasses.replace(spec, samples=int(samples))
    runs = expand_runs(spec)
    first = runs[0].system_key
    draws = []
    for r in runs:
        if r.system_key != first:
            continue
        p = r.params
        arm = {k: p[f"Arm.{k}"] for k in ("m1", "dm1", "m2", "dm2") if f"Arm.{k}" in p}
        for k in ("d_amp", "d_vel", "d_pos"):
            if f"Arm.{k}[1]" in p:
                arm[k] = (p[f"Arm.{k}[1]"], p[f"Arm.{k}[2]"])
        x0 = (p.get("Arm.q0[1]", 1.2), p.get("Arm.q0[2]", 0.4), 0.0, 0.0)
        draws.append({"arm": arm, "x0": x0})
    return draws


def _jobs(study: str, controllers: Sequence[str], t_end: float, samples: int,
          spec: str | Path, noise_levels: Sequence[float], g_scales: Sequence[float]
          ) -> list[dict[str, Any]]:
    jobs: list[dict[str, Any]] = []
    base = {"t_end": t_end, "ss_start": 5.0 if t_end > 5.0 else t_end / 2, "study": study}
    if study == "noise":
        for nl in noise_levels:
            for c in controllers:
                jobs.append(dict(base, controller=c, noise=nl, seed=1, draw=0))
    elif study == "gscale":
        for c in controllers:
            for g in g_scales:
                jobs.append(dict(base, controller=c, g_scale=g, draw=0))
        jobs.append(dict(base, controller="FSTC", g_scale=1.0, draw=0, reference=True))
    elif study == "widened":
        for j, d in enumerate(widened_draws(spec, samples)):
            for nl in noise_levels:
                for c in controllers:
                    jobs.append(dict(base, controller=c, noise=nl, seed=1000 + j, draw=j,
                                     arm=d["arm"], x0=list(d["x0"])))
    else:
        raise ValueError(f"study: expected one of noise, gscale, widened, got {study!r}")
    return jobs


def run_study(study: str, *, controllers: Sequence[str] = CONTROLLERS, t_end: float = 20.0,
              samples: int = 30, spec: str | Path = "cosim/specs/widened_uncertainty.toml",
              noise_levels: Sequence[float] | None = None,
              g_scales: Sequence[float] = G_SCALES, workers: int = 1,
              progress: Callable[[str], None] | None = None) -> list[dict[str, Any]]:
    """Run one study (``noise``, ``gscale`` or ``widened``); returns the per-run rows."""
    if not 1 <= int(workers) <= 64:
        raise ValueError(f"workers: expected an integer in [1, 64], got {workers!r}")
    if not 1 <= int(samples) <= 10_000:
        raise ValueError(f"samples: expected an integer in [1, 10000], got {samples!r}")
    if not (math.isfinite(t_end) and 0.1 <= t_end <= 600):
        raise ValueError(f"t_end: expected seconds in [0.1, 600], got {t_end!r}")
    if noise_levels is None:
        noise_levels = NOISE_LEVELS if study == "noise" else (0.0, 1e-3)
    if "FSTC" not in controllers:
        controllers = ("FSTC", *controllers)
    jobs = _jobs(study, controllers, t_end, samples, spec, noise_levels, g_scales)
    rows: list[dict[str, Any]] = []
    if workers == 1:
        for i, j in enumerate(jobs):
            rows.append(evaluate(j))
            if progress:
                progress(f"{study}: {i + 1}/{len(jobs)}")
    else:
        with ProcessPoolExecutor(max_workers=int(workers)) as ex:
            for i, r in enumerate(ex.map(evaluate, jobs)):
                rows.append(r)
                if progress:
                    progress(f"{study}: {i + 1}/{len(jobs)}")
    return compare_to_fstc(rows)


def compare_to_fstc(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Add ``track_x`` (min over joints of FSTC rms / rms), ``chat_ratio``, ``tv_ratio`` (max over
    joints of ratio to FSTC) and ``better5_smoother`` to each row, against the FSTC row of the
    same study, draw and noise level, with the paper's G-hat."""
    ref: dict[tuple, dict[str, Any]] = {}
    for r in rows:
        if r["controller"] == "FSTC" and float(r.get("g_scale", 1.0)) == 1.0:
            ref[(r["study"], r["draw"], float(r.get("noise", 0.0)))] = r
    for r in rows:
        f = ref.get((r["study"], r["draw"], float(r.get("noise", 0.0))))
        if f is None or "rms_e_ss" not in r or "rms_e_ss" not in f:
            r.update(track_x=None, chat_ratio=None, tv_ratio=None, better5_smoother=False)
            continue
        r["track_x"] = min(a / b if b > 0 else math.inf for a, b in zip(f["rms_e_ss"],
                                                                         r["rms_e_ss"]))
        r["chat_ratio"] = max(a / b if b > 0 else math.inf for a, b in zip(r["chattering_ss"],
                                                                            f["chattering_ss"]))
        r["tv_ratio"] = max(a / b if b > 0 else math.inf for a, b in zip(r["tv_u_per_s_ss"],
                                                                          f["tv_u_per_s_ss"]))
        r["better5_smoother"] = bool(r["bounded"] and r["track_x"] >= 5 and r["chat_ratio"] <= 1
                                     and r["tv_ratio"] <= 1)
    return rows


def _pair(v) -> str:
    return "-" if v is None else f"{v[0]:.4g} / {v[1]:.4g}"


def _r(v) -> str:
    return "-" if v is None else f"{v:.3g}"


def _table_runs(rows: list[dict[str, Any]], key: str) -> list[str]:
    lines = [f"| {key} | controller | bounded | rms_e_ss (rad) | chattering_ss (N.m) | "
             "tv_u_per_s_ss (N.m/s) | track x FSTC | chat / FSTC | TV / FSTC | 5x & smoother |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r.get("reference"):
            continue
        lines.append(
            f"| {r.get(key, '')} | {r['controller']} | {'yes' if r['bounded'] else 'NO'} | "
            f"{_pair(r.get('rms_e_ss'))} | {_pair(r.get('chattering_ss'))} | "
            f"{_pair(r.get('tv_u_per_s_ss'))} | {_r(r['track_x'])} | {_r(r['chat_ratio'])} | "
            f"{_r(r['tv_ratio'])} | {'yes' if r['better5_smoother'] else 'no'} |")
    return lines


def _table_widened(rows: list[dict[str, Any]]) -> list[str]:
    import numpy as np

    lines = ["| noise (rad/s) | controller | draws | bounded | 5x & smoother | better & "
             "smoother | track x FSTC (median / min) | chat / FSTC (median / max) | "
             "TV / FSTC (median / max) |", "|---|---|---|---|---|---|---|---|---|"]
    groups: dict[tuple, list] = {}
    for r in rows:
        groups.setdefault((float(r.get("noise", 0.0)), r["controller"]), []).append(r)
    for (nl, c), rs in sorted(groups.items(), key=lambda kv: (kv[0][0], CONTROLLERS.index(
            kv[0][1]) if kv[0][1] in CONTROLLERS else 99)):
        ok = [r for r in rs if r["track_x"] is not None]
        tx = np.array([r["track_x"] for r in ok]) if ok else np.array([np.nan])
        ch = np.array([r["chat_ratio"] for r in ok]) if ok else np.array([np.nan])
        tv = np.array([r["tv_ratio"] for r in ok]) if ok else np.array([np.nan])
        both1 = sum(1 for r in ok if r["bounded"] and r["track_x"] >= 1 and r["chat_ratio"] <= 1
                    and r["tv_ratio"] <= 1)
        n = len(rs)
        lines.append(
            f"| {nl:g} | {c} | {n} | {sum(r['bounded'] for r in rs)}/{n} | "
            f"{sum(r['better5_smoother'] for r in rs)}/{n} | {both1}/{n} | "
            f"{np.median(tx):.3g} / {np.min(tx):.3g} | {np.median(ch):.3g} / {np.max(ch):.3g} | "
            f"{np.median(tv):.3g} / {np.max(tv):.3g} |")
    return lines


def _figures(rows: list[dict[str, Any]], out: Path) -> list[Path]:
    """Tracking (mean rms_e_ss of the joints) vs chattering (mean chattering_ss), log-log, one
    figure per noise level, one point per run."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    paths = []
    for nl in sorted({float(r.get("noise", 0.0)) for r in rows}):
        fig = Figure(figsize=(6.4, 4.8))
        FigureCanvasAgg(fig)
        ax = fig.add_subplot(1, 1, 1)
        for c in CONTROLLERS:
            pts = [r for r in rows if r["controller"] == c and float(r.get("noise", 0.0)) == nl
                   and "rms_e_ss" in r]
            if not pts:
                continue
            ax.scatter([sum(r["chattering_ss"]) / 2 for r in pts],
                       [sum(r["rms_e_ss"]) / 2 for r in pts], s=14, label=c,
                       marker="o" if c in ("FSTC", "IT2-AFSTC") else "^")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("chattering_ss, mean of the joints (N.m)")
        ax.set_ylabel("rms_e_ss, mean of the joints (rad)")
        ax.set_title(f"widened uncertainty, velocity noise {nl:g} rad/s "
                     "(presets: beyond the paper)")
        ax.legend(fontsize=7)
        ax.grid(True, which="both", alpha=0.3)
        p = out / f"tracking_vs_chattering_noise{nl:g}.png"
        fig.savefig(p, dpi=110)
        paths.append(p)
    return paths


def write_tables(results: dict[str, list[dict[str, Any]]], out: str | Path,
                 settings: dict[str, Any] | None = None) -> Path:
    """Write ``beyond.json``, ``beyond.md`` (and the widened figures) into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "beyond.json").write_text(json.dumps(results, indent=1, default=str))
    lines = ["# Beyond the paper: presets against FSTC and IT2-AFSTC (issue 13)", "",
             "Presets (`IT2-AFSTC-smooth`, `-smooth-noise`, `-robust-G`) are this project's, "
             "**not the paper's**. Printed plant, h = 1 ms; ratios against FSTC (paper G-hat) on "
             "the same draw and noise; '5x & smoother' = rms_e_ss <= FSTC/5, chattering_ss and "
             "tv_u_per_s_ss <= FSTC, both joints.", ""]
    for k, v in (settings or {}).items():
        lines.append(f"- {k}: {v}")
    if "noise" in results:
        lines += ["", "## Paper run, velocity noise levels", ""]
        lines += _table_runs(results["noise"], "noise")
    if "gscale" in results:
        lines += ["", "## Paper run, initial G-hat scaled (ratios against FSTC with the paper's "
                  "G-hat)", ""]
        lines += _table_runs(results["gscale"], "g_scale")
    if "widened" in results:
        lines += ["", "## Widened uncertainty (paired draws)", ""]
        lines += _table_widened(results["widened"])
        for p in _figures(results["widened"], out):
            lines += ["", f"![{p.stem}]({p.name})"]
    path = out / "beyond.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def main(argv: list[str] | None = None) -> int:
    """Command line (see the module docstring)."""
    ap = argparse.ArgumentParser(prog="python -m cosim.campaign.beyond", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, help="output folder (created)")
    ap.add_argument("--study", nargs="+", choices=("noise", "gscale", "widened"),
                    default=["noise", "gscale", "widened"])
    ap.add_argument("--samples", type=int, default=30, help="draws of the widened study")
    ap.add_argument("--spec", default="cosim/specs/widened_uncertainty.toml")
    ap.add_argument("--noise", type=float, nargs="+", default=None,
                    help="velocity noise levels (rad/s std)")
    ap.add_argument("--t-end", type=float, default=20.0)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    if a.noise is not None and any(not (math.isfinite(v) and 0 <= v <= 1) for v in a.noise):
        ap.error(f"--noise: expected std values in [0, 1] rad/s, got {a.noise}")
    results = {}
    for st in a.study:
        results[st] = run_study(st, t_end=a.t_end, samples=a.samples, spec=a.spec,
                                noise_levels=a.noise, workers=a.workers,
                                progress=None if a.quiet else print)
    path = write_tables(results, a.out, {"t_end (s)": a.t_end, "samples": a.samples,
                                         "spec": a.spec})
    print(f"report: {path}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())

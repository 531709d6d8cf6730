"""What a tuning writes: ``trials.csv``, ``validation.csv``, ``report.md`` with the
tracking-versus-chattering plot of the trials and their front, ``tune.json``.

The front is the set of completed trials no other trial beats in both robust measures
(tracking and chattering quantiles over the draws).
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .score import DRAW_KEYS

__all__ = ["front", "summarise_validation", "write_report", "write_trials_csv",
           "write_validation_csv"]


def _f(x: Any) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        if math.isnan(x):
            return "-"
        if math.isinf(x):
            return "inf"
        return f"{x:.4g}"
    return str(x)


def _cell(v: Any) -> str:
    """One CSV cell: round-trip floats, ``true``/``false``, empty for None."""
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(v) if isinstance(v, float) else str(v)


def _finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x)


def front(records: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """The completed trials on the tracking-chattering front (sorted by tracking)."""
    pts = [r for r in records if r["state"] == "COMPLETE" and _finite(r["score"].get(
        "tracking")) and _finite(r["score"].get("chattering"))]
    pts.sort(key=lambda r: (r["score"]["tracking"], r["score"]["chattering"]))
    out, best_c = [], math.inf
    for r in pts:
        if r["score"]["chattering"] < best_c:
            out.append(r)
            best_c = r["score"]["chattering"]
    return out


def write_trials_csv(path: Path, records: Sequence[Mapping[str, Any]],
                     dims: Sequence[str], n: int) -> Path:
    """Every trial: number, state, objective, the robust measures, its parameters, and per
    draw its status and per-channel metrics."""
    n_draws = max((len(r["draws"]) for r in records), default=0)
    score_cols = ["objective", "tracking", "chattering", "goal_met", "draws_met"]
    cols = ["trial", "state", "start", *score_cols, *dims]
    for j in range(n_draws):
        cols.append(f"d{j}_status")
        cols += [f"d{j}_{k}[{i}]" for k in DRAW_KEYS for i in range(1, n + 1)]
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(cols)
        for r in records:
            sc = r["score"]
            row: dict[str, Any] = {"trial": r["trial"], "state": r["state"],
                                   "start": r["start"],
                                   "objective": r["value"]}
            for k in score_cols[1:]:
                row[k] = sc.get(k)
            row.update(r["params"])
            for j, d in enumerate(r["draws"]):
                row[f"d{j}_status"] = d.get("status")
                for k in DRAW_KEYS:
                    for i in range(1, n + 1):
                        row[f"d{j}_{k}[{i}]"] = d.get(f"{k}[{i}]")
            w.writerow([_cell(row.get(c)) for c in cols])
    tmp.replace(path)
    return path


def write_validation_csv(path: Path, validation: Mapping[str, Any],
                         draws: Sequence[Any], n: int) -> Path:
    """One row per (controller, validation draw): the draw's inputs, noise seed, metrics
    and measures against the baseline."""
    rows = []
    for ctrl, entries in validation["measures"].items():
        for d, m in zip(draws, entries):
            row = {"controller": ctrl, "draw": d.index, "noise_seed": d.noise_seed,
                   **d.inputs, "status": m["status"], "tracking": m["tracking"],
                   "chattering": m["chattering"], "met": m["met"]}
            for k in DRAW_KEYS:
                for i, v in enumerate(m[k], 1):
                    row[f"{k}[{i}]"] = v
            rows.append(row)
    cols = list(dict.fromkeys(k for r in rows for k in r))
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(cols)
        for r in rows:
            w.writerow([_cell(r.get(c)) for c in cols])
    return path


def summarise_validation(measures: Mapping[str, Sequence[Mapping[str, Any]]]
                         ) -> dict[str, dict[str, Any]]:
    """Per controller over the validation draws: bounded fraction, fraction meeting the goal,
    median and worst tracking and chattering measures."""
    import numpy as np

    out = {}
    for ctrl, ms in measures.items():
        n = len(ms)
        t = np.array([m["tracking"] for m in ms], dtype=float)
        c = np.array([m["chattering"] for m in ms], dtype=float)
        tf, cf = t[~np.isnan(t)], c[~np.isnan(c)]
        out[ctrl] = {
            "draws": n, "bounded": sum(m["status"] == "bounded" for m in ms) / n if n else 0,
            "met": sum(bool(m["met"]) for m in ms) / n if n else 0,
            "tracking_median": float(np.median(tf)) if tf.size else math.nan,
            "tracking_worst": float(tf.max()) if tf.size else math.nan,
            "chattering_median": float(np.median(cf)) if cf.size else math.nan,
            "chattering_worst": float(cf.max()) if cf.size else math.nan}
    return out


def _plot(out: Path, records: Sequence[Mapping[str, Any]], best: int | None,
          goal_lines: tuple[float | None, float | None], labels: tuple[str, str]) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    pts = [r for r in records if r["state"] == "COMPLETE" and _finite(r["score"].get(
        "tracking")) and _finite(r["score"].get("chattering"))]
    if pts:
        ax.plot([r["score"]["tracking"] for r in pts], [r["score"]["chattering"] for r in pts],
                "o", color="#8d99ae", ms=4, alpha=0.7, label="trials")
    fr = front(records)
    if fr:
        ax.step([r["score"]["tracking"] for r in fr], [r["score"]["chattering"] for r in fr],
                "-", where="post", color="#e63946", lw=1.5, label="front")
        ax.plot([r["score"]["tracking"] for r in fr], [r["score"]["chattering"] for r in fr],
                "o", color="#e63946", ms=5)
    for r in pts:
        if r["start"]:
            ax.plot(r["score"]["tracking"], r["score"]["chattering"], "s", color="#1d3557",
                    ms=8, label="start")
            break
    for r in pts:
        if r["trial"] == best:
            ax.plot(r["score"]["tracking"], r["score"]["chattering"], "*", color="#ffb703",
                    ms=15, mec="k", label="best")
    tx, cy = goal_lines
    if tx is not None:
        ax.axvline(tx, ls="--", color="k", lw=0.8, label="goal")
    if cy is not None:
        ax.axhline(cy, ls="--", color="k", lw=0.8)
    pos = [v for r in pts for v in (r["score"]["tracking"], r["score"]["chattering"])]
    if pos and min(pos) > 0:
        ax.set_xscale("log")
        ax.set_yscale("log")
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    ax.grid(True, alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title("Trials: tracking against chattering (robust over the draws)")
    fig.tight_layout()
    name = "fig_front.png"
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    return name


def _bounds(goal: Mapping[str, Any]) -> str:
    """The relative chattering bound as the report states it: one factor, or the chattering
    index's and the TV's when ``tv_ratio`` differs."""
    c, tv = goal["chattering_ratio"], goal.get("tv_ratio", goal["chattering_ratio"])
    return f"{c:g}x" if tv == c else f"{c:g}x (chattering) and {tv:g}x (TV)"


def write_report(out: Path, info: Mapping[str, Any], records: Sequence[Mapping[str, Any]],
                 validation: Mapping[str, Any] | None) -> Path:
    """``report.md`` and ``fig_front.png`` of a tuning (``info``: the run's summary, see
    :func:`cosim.tune.tuner.run_tune`)."""
    goal = info["goal"]
    rel = goal.get("baseline") is not None
    base = info["baseline"]  # by its name or file name, as the controller
    q = goal["quantile"]
    qname = "worst draw" if q == 1.0 else f"{q:.0%} quantile over the draws"
    if rel:
        labels = (f"tracking: RMS e_ss / {base}'s ({qname})",
                  f"chattering, TV per s / {base}'s ({qname})")
        lines_at = (1.0 / goal["tracking_ratio"], goal["chattering_ratio"])
    else:
        labels = (f"RMS e_ss ({info.get('e_unit', '')}, {qname})",
                  f"chattering / bound ({qname})")
        lines_at = (goal["rms_e_ss"], 1.0 if goal.get("chattering") or goal.get("tv_per_s")
                    else None)
    fig = _plot(out, records, info.get("best_trial"), lines_at, labels)
    complete = [r for r in records if r["state"] == "COMPLETE"]
    best = next((r for r in records if r["trial"] == info.get("best_trial")), None)
    start = next((r for r in complete if r["start"]), None)
    L = [f"# Tuning: {info['name']}", "",
         f"- spec `{info['spec']}` (hash `{info['spec_hash'][:12]}`); system "
         f"{info['system']}; controller tuned: {info['controller']}",
         "- goal: " + (f"every channel's RMS e_ss {goal['tracking_ratio']:g}x better than "
                        f"{base}'s, chattering and TV per second at most "
                        f"{_bounds(goal)} its" if rel else
                        f"RMS e_ss <= {goal['rms_e_ss']:g}" +
                        (f", chattering <= {goal['chattering']:g}" if goal.get("chattering")
                         else "") + (f", TV/s <= {goal['tv_per_s']:g}" if goal.get("tv_per_s")
                                     else "")) + f", on the {qname}",
         f"- optimiser: optuna {info['sampler']} ({info['optuna']}); {len(complete)} trials "
         f"complete ({len(records) - len(complete)} failed or interrupted), {info['draws']} "
         f"draws each, horizon {info['stop_time']:g} s at {info['step']:g} s",
         ]
    tm = info.get("timing") or {}
    if tm.get("trials_run"):
        L.append(f"- this session: {tm['trials_run']} trials in {tm['search_s']:.1f} s "
                 f"({tm['trials_per_min']:.1f} trials/min, "
                 f"{tm['trials_per_min'] * info['draws']:.0f} runs/min) on "
                 f"{tm['workers']} worker(s)")
    L += ["", "## Best trial", ""]
    if best is None:
        L.append("No trial completed.")
    else:
        met = best["score"].get("goal_met")
        L.append(f"Trial {best['trial']} ({'meets' if met else 'does not meet'} the goal on "
                 f"the search draws; {best['score'].get('draws_met')} of "
                 f"{best['score'].get('draws')} draws meet it). `best.toml` holds it "
                 f"(`python build_fmus.py --config {out.name}/best.toml --name NAME`).")
        L += ["", "| parameter | range | start | best |", "| --- | --- | --- | --- |"]
        for d in info["dims"]:
            sv = start["params"].get(d["name"]) if start else None
            L.append(f"| {d['name']} ({d['key']}) | [{d['lo']:g}, {d['hi']:g}]"
                     f"{' log' if d['log'] else ''} | {_f(sv)} | "
                     f"{_f(best['params'].get(d['name']))} |")
        L += ["", "| on the search draws | tracking | chattering | objective |",
              "| --- | --- | --- | --- |"]
        for label, r in (("start", start), ("best", best)):
            if r is not None:
                L.append(f"| {label} (trial {r['trial']}) | {_f(r['score'].get('tracking'))} "
                         f"| {_f(r['score'].get('chattering'))} | {_f(r['value'])} |")
    if validation is not None:
        summ = validation["summary"]
        L += ["", f"## Validation: {validation['draws']} fresh draws", "",
              f"Plant draws from seed {validation['seed']} (another stream than the search's)"
              + (" and sensor noise seeds that the search never used" if any(
                  s is not None for s in validation.get("noise_seeds", [])) else "")
              + " (`validation.csv`); each controller against "
              + (f"{base} on the same draw." if rel else "the absolute bounds."),
              "", "| controller | bounded | draws meeting the goal | tracking median / worst "
              "| chattering median / worst |", "| --- | --- | --- | --- | --- |"]
        for ctrl, s in summ.items():
            L.append(f"| {ctrl} | {s['bounded']:.0%} | {s['met']:.0%} | "
                     f"{_f(s['tracking_median'])} / {_f(s['tracking_worst'])} | "
                     f"{_f(s['chattering_median'])} / {_f(s['chattering_worst'])} |")
        if rel:
            L += ["", f"Tracking: max over the channels of RMS e_ss / {base}'s "
                  f"(below {1 / goal['tracking_ratio']:.3g} meets the goal); chattering: max "
                  f"over the channels of the chattering index and TV per second / "
                  f"{base}'s (at most {_bounds(goal)})."]
    fr = front(records)
    L += ["", "## Trials and front", "", f"![tracking against chattering]({fig})", "",
          "| front trial | tracking | chattering | objective |", "| --- | --- | --- | --- |"]
    for r in fr[:30]:
        L.append(f"| {r['trial']} | {_f(r['score']['tracking'])} | "
                 f"{_f(r['score']['chattering'])} | {_f(r['value'])} |")
    L += ["", "Files: `trials.csv` (every trial: parameters, per-draw metrics), "
          "`validation.csv`, `best.toml`, `study.journal` (optuna; `--resume` continues it), "
          "`tune.json`.", ""]
    path = out / "report.md"
    path.write_text("\n".join(L))
    (out / "tune.json").write_text(json.dumps({**info, "validation": validation and {
        k: v for k, v in validation.items() if k != "measures"}}, indent=2, default=str) + "\n")
    return path

"""Summary report of a campaign: ``report.md`` and figures (matplotlib, Agg).

``write_report(DIR)`` reads ``DIR/results.csv`` and ``DIR/campaign.json`` (written by
:func:`cosim.campaign.execute.run_campaign`) and writes into ``DIR``:

* ``fig_rms_e_ss.png``: distribution (box plot with the runs as points) of the steady-state
  RMS error per controller (group);
* ``fig_chattering.png``: the same for the chattering index;
* ``fig_error_vs_<param>.png``: steady-state RMS error against each numeric varied input
  (one colour per group; diverged runs as crosses at the top of the axis);
* ``fig_status.png``: fraction of runs per status (bounded, unbounded, diverged, failed);
* ``report.md``: the campaign, the robustness table and the figures.

Robustness table, per group: runs, fraction bounded / unbounded / diverged / failed, median
and 95th percentile of the steady-state RMS error (``rms_e_ss``: RMS over the joints of the
per-joint RMS over the window) and of the chattering index (``chattering_ss``, same
combination).  Percentiles are taken over the runs that did not fail, a diverged run counting
as +inf (so a p95 of "inf" means more than 5 % diverged): a controller is not made to look
better by dropping the runs it lost.

``python -m cosim.campaign.report DIR`` rewrites the report of a finished campaign.
"""

from __future__ import annotations

import json
import math
import os
import re
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .spec import STATUSES
from .table import read_table

__all__ = ["robustness_table", "write_report", "format_table", "group_of"]

_COLORS = {"bounded": "#2a9d8f", "unbounded": "#e9c46a", "diverged": "#e76f51",
           "failed": "#6c757d"}


def group_of(row: Mapping[str, Any]) -> str:
    """The group a row is reported under: its controller (paper loop) or system."""
    return str(row.get("controller", row.get("system", "all")))


def _metric(rows: Sequence[Mapping[str, Any]], key: str) -> np.ndarray:
    """Values of ``key`` over the non-failed rows; diverged (or NaN) -> +inf."""
    out = []
    for r in rows:
        if r.get("status") == "failed":
            continue
        v = r.get(key)
        ok = isinstance(v, (int, float)) and math.isfinite(v) and r.get("status") != "diverged"
        out.append(float(v) if ok else math.inf)
    return np.asarray(out, dtype=float)


def _pct(a: np.ndarray, q: float) -> float:
    if a.size == 0:
        return math.nan
    # 'inverted_cdf' keeps inf where the order statistic is inf (no inf - inf = nan)
    return float(np.percentile(a, q, method="inverted_cdf")) if np.isinf(a).any() \
        else float(np.percentile(a, q))


def robustness_table(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per group: counts, fractions per status, median/p95 of rms_e_ss and chattering_ss."""
    groups: dict[str, list[Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault(group_of(r), []).append(r)
    table = []
    for g, rs in groups.items():
        n = len(rs)
        entry: dict[str, Any] = {"group": g, "runs": n}
        for s in STATUSES:
            entry[f"frac_{s}"] = sum(1 for r in rs if r.get("status") == s) / n
        e = _metric(rs, "rms_e_ss")
        c = _metric(rs, "chattering_ss")
        entry.update(rms_e_ss_median=_pct(e, 50), rms_e_ss_p95=_pct(e, 95),
                     chattering_median=_pct(c, 50), chattering_p95=_pct(c, 95))
        table.append(entry)
    return table


def _f(x: float) -> str:
    if isinstance(x, float) and math.isinf(x):
        return "inf"
    if isinstance(x, float) and math.isnan(x):
        return "-"
    return f"{x:.4g}"


def _unit_of(units: Sequence[str]) -> str:
    """One label for the channels' units: the common unit, or each channel's joined by ", "
    (``"-"`` where none is declared)."""
    us = list(dict.fromkeys(u or "-" for u in units))
    return ", ".join(us) if us else "-"


def format_table(table: Sequence[Mapping[str, Any]], e_unit: str = "rad",
                 u_unit: str = "N.m") -> str:
    """The robustness table as Markdown (``e_unit``, ``u_unit``: the error's and the
    control's units, from the model descriptions)."""
    head = (f"| controller | runs | bounded | unbounded | diverged | failed | RMS e_ss median "
            f"({e_unit}) | RMS e_ss p95 ({e_unit}) | chattering median ({u_unit}) | "
            f"chattering p95 ({u_unit}) |")
    lines = [head, "|" + "---|" * 10]
    for t in table:
        lines.append(
            f"| {t['group']} | {t['runs']} | {t['frac_bounded']:.0%} | "
            f"{t['frac_unbounded']:.0%} | {t['frac_diverged']:.0%} | {t['frac_failed']:.0%} | "
            f"{_f(t['rms_e_ss_median'])} | {_f(t['rms_e_ss_p95'])} | "
            f"{_f(t['chattering_median'])} | {_f(t['chattering_p95'])} |")
    return "\n".join(lines)


def _finite(rows: Sequence[Mapping[str, Any]], key: str) -> np.ndarray:
    vals = [r.get(key) for r in rows if r.get("status") in ("bounded", "unbounded")]
    a = np.asarray([v for v in vals if isinstance(v, (int, float)) and math.isfinite(v)],
                   dtype=float)
    return a


def _box(ax: Any, groups: dict[str, list[Mapping[str, Any]]], key: str, ylabel: str) -> None:
    names = list(groups)
    data = [_finite(groups[g], key) for g in names]
    pos = np.arange(1, len(names) + 1)
    nonempty = [i for i, d in enumerate(data) if d.size]
    if nonempty:
        ax.boxplot([data[i] for i in nonempty], positions=pos[nonempty], widths=0.5,
                   showfliers=False)
    rng = np.random.default_rng(0)
    for i, d in enumerate(data):
        if d.size:
            ax.plot(pos[i] + rng.uniform(-0.12, 0.12, d.size), d, "o", ms=3, alpha=0.5,
                    color="#264653")
    ax.set_xticks(pos)
    ax.set_xticklabels([f"{g}\n(n={data[i].size}/{len(groups[g])})"
                        for i, g in enumerate(names)])
    allv = np.concatenate([d for d in data if d.size]) if nonempty else np.array([])
    if allv.size and allv.min() > 0 and allv.max() / allv.min() > 50:
        ax.set_yscale("log")
    ax.set_ylabel(ylabel)
    ax.grid(True, axis="y", alpha=0.3)


def _safe_name(s: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", s).strip("_")


def _error_vs(plt: Any, out: Path, rows: Sequence[Mapping[str, Any]],
              groups: Mapping[str, Sequence[Mapping[str, Any]]], names: Sequence[str],
              e_unit: str = "rad") -> str:
    """One panel per varied parameter: rms_e_ss against it, a colour per group; diverged
    runs as crosses above the finite ones."""
    ncol = min(3, len(names))
    nrow = math.ceil(len(names) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.3 * nrow), squeeze=False)
    fin = [r["rms_e_ss"] for r in rows if r.get("status") in ("bounded", "unbounded")
           and isinstance(r.get("rms_e_ss"), float) and math.isfinite(r["rms_e_ss"])]
    top = max(fin) * 2.0 if fin else 1.0
    for ax, v in zip(axes.flat, names):
        for i, (g, rs) in enumerate(groups.items()):
            ok = [r for r in rs if r.get("status") in ("bounded", "unbounded")]
            ax.plot([r[v] for r in ok], [r["rms_e_ss"] for r in ok], "o", ms=3.5, alpha=0.7,
                    color=f"C{i}", label=g)
            bad = [r for r in rs if r.get("status") == "diverged"]
            if bad:
                ax.plot([r[v] for r in bad], [top] * len(bad), "x", color=f"C{i}", ms=6,
                        label=f"{g} diverged")
        if fin:
            ax.set_yscale("log")
        ax.set_xlabel(v)
        ax.set_ylabel(f"RMS e_ss ({e_unit})")
        ax.grid(True, alpha=0.3)
    for ax in list(axes.flat)[len(names):]:
        ax.axis("off")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", ncol=min(6, len(labels)), fontsize=8)
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    name = "fig_error_vs_params.png"
    fig.savefig(out / name, dpi=100)
    plt.close(fig)
    return name


def _heatmap(plt: Any, out: Path, rows: Sequence[Mapping[str, Any]], axes: Sequence[str],
             group: str, index: int, e_unit: str = "rad") -> str | None:
    """rms_e_ss over a two-axis grid (median over the draws at each point)."""
    xs = sorted({r[axes[0]] for r in rows})
    ys = sorted({r[axes[1]] for r in rows})
    if len(xs) < 2 or len(ys) < 2:
        return None
    z = np.full((len(ys), len(xs)), np.nan)
    for j, y in enumerate(ys):
        for i, x in enumerate(xs):
            vals = _metric([r for r in rows if r[axes[0]] == x and r[axes[1]] == y], "rms_e_ss")
            if vals.size:
                z[j, i] = _pct(vals, 50)
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    zz = np.where(np.isinf(z), np.nan, z)
    im = ax.imshow(np.log10(zz), origin="lower", cmap="viridis", aspect="auto")
    for j in range(len(ys)):
        for i in range(len(xs)):
            ax.text(i, j, "div." if np.isinf(z[j, i]) else _f(float(z[j, i])), ha="center",
                    va="center", fontsize=7, color="w")
    ax.set_xticks(range(len(xs)))
    ax.set_xticklabels([_f(float(x)) for x in xs])
    ax.set_yticks(range(len(ys)))
    ax.set_yticklabels([_f(float(y)) for y in ys])
    ax.set_xlabel(axes[0])
    ax.set_ylabel(axes[1])
    ax.set_title(f"{group}: steady-state RMS error ({e_unit})")
    fig.colorbar(im, ax=ax, label="log10 RMS e_ss")
    fig.tight_layout()
    name = f"fig_grid_{_safe_name(group)}_{index}.png"
    fig.savefig(out / name, dpi=100)
    plt.close(fig)
    return name


def write_report(out_dir: str | os.PathLike) -> Path:
    """Write ``report.md`` and the figures for the campaign in ``out_dir``; returns the
    report's path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    rows = read_table(out / "results.csv")
    meta = json.loads((out / "campaign.json").read_text())
    groups: dict[str, list[Mapping[str, Any]]] = {}
    for r in rows:
        groups.setdefault(group_of(r), []).append(r)
    figs: list[tuple[str, str]] = []
    ch = meta.get("channels") or {}
    # campaigns of earlier versions recorded no channels: those were the paper's arm
    e_names = ch.get("error") or ["Controller.e[1]", "Controller.e[2]"]
    u_names = ch.get("control") or ["Controller.u[1]", "Controller.u[2]"]
    e_unit = _unit_of(ch["error_units"]) if "error_units" in ch else "rad"
    u_unit = _unit_of(ch["control_units"]) if "control_units" in ch else "N.m"

    for key, ylabel, title, name, caption in (
        ("rms_e_ss", f"steady-state RMS error ({e_unit})",
         "Steady-state RMS error (finite runs)", "fig_rms_e_ss.png",
         "Steady-state RMS error per controller"),
        ("chattering_ss", f"chattering index ({u_unit})", "Chattering index (finite runs)",
         "fig_chattering.png", "Chattering per controller"),
    ):
        fig, ax = plt.subplots(figsize=(1.8 + 1.6 * len(groups), 4))
        _box(ax, groups, key, ylabel)
        ax.set_title(title)
        fig.tight_layout()
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        figs.append((name, caption))

    fig, ax = plt.subplots(figsize=(1.8 + 1.6 * len(groups), 4))
    bottom = np.zeros(len(groups))
    names = list(groups)
    for s in STATUSES:
        frac = np.array([sum(1 for r in groups[g] if r.get("status") == s) / len(groups[g])
                         for g in names])
        ax.bar(names, frac, bottom=bottom, color=_COLORS[s], label=s)
        for i, (b, f) in enumerate(zip(bottom, frac)):
            if f >= 0.06:
                ax.text(i, b + f / 2, f"{f:.0%}", ha="center", va="center", fontsize=8)
        bottom += frac
    ax.set_ylim(0, 1)
    ax.set_ylabel("fraction of runs")
    ax.set_title("Outcome of the runs")
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig_status.png", dpi=110)
    plt.close(fig)
    figs.append(("fig_status.png", "Fraction of runs bounded / unbounded / diverged / failed"))

    swept = [v for v in meta.get("swept", meta.get("varied", [])) if v != "controller"]
    numeric = [v for v in swept if rows and all(
        isinstance(r.get(v), (int, float)) and not isinstance(r.get(v), bool) for r in rows)]
    if numeric:
        name = _error_vs(plt, out, rows, groups, numeric, e_unit)
        figs.append((name, "Steady-state RMS error vs the varied parameters"))
    grid = [v for v in meta.get("grid", []) if v in numeric]
    if len(grid) == 2:
        for i, (g, rs) in enumerate(groups.items()):
            name = _heatmap(plt, out, rs, grid, g, i, e_unit)
            if name:
                figs.append((name, f"Steady-state RMS error over the grid ({g})"))

    table = robustness_table(rows)
    counts = {s: sum(1 for r in rows if r.get("status") == s) for s in STATUSES}
    lines = [
        f"# Campaign {meta.get('name', '')}",
        "",
        f"- spec: `{meta.get('spec_file')}` (hash `{str(meta.get('spec_hash', ''))[:12]}`)",
        f"- runs: {len(rows)} of {meta.get('runs')}; "
        + ", ".join(f"{v} {k}" for k, v in counts.items()),
        f"- horizon {meta.get('stop_time')} s, step {meta.get('step')} s, steady-state window "
        f"from {meta.get('ss_start')} s; varied: {', '.join(meta.get('varied', [])) or '-'}",
    ]
    if meta.get("elapsed_s") is not None:
        rpm = meta.get("runs_per_min")
        lines.append(f"- wall time {meta['elapsed_s']:.1f} s for {meta.get('new_runs')} runs"
                     + (f" ({rpm:.1f} runs/min)" if rpm else ""))
    lines += [
        "",
        f"Status: **bounded** = finite and max |e_i| over the last 75 % of the horizon below "
        f"{meta.get('bound', 0.5):g} {e_unit}; **unbounded** = finite but not bounded; "
        f"**diverged** = non-finite or a state beyond +-{meta.get('diverge', 100.0):g}; "
        "**failed** = an FMU error or a crashed co-simulation process.",
        "",
        "## Robustness",
        "",
        format_table(table, e_unit, u_unit),
        "",
        f"RMS e_ss: RMS over the {len(e_names)} error channel(s) ({', '.join(e_names)}) of "
        f"the tracking error over the steady-state window; chattering: RMS over the "
        f"{len(u_names)} control channel(s) ({', '.join(u_names)}) of the control "
        "high-passed at 10 Hz (DESIGN.md section 3). Units from the model descriptions. "
        "Percentiles over the runs that did not fail, diverged runs counted as +inf.",
        "",
        "## Figures",
        "",
    ]
    for name, caption in figs:
        lines += [f"![{caption}]({name})", ""]
    failed = [r for r in rows if r.get("status") == "failed"]
    if failed:
        lines += ["## Failed runs", ""]
        for r in failed[:50]:
            lines.append(f"- run {r['run_id']} ({group_of(r)}): {r.get('error', '')}")
        lines.append("")
    path = out / "report.md"
    path.write_text("\n".join(lines))
    (out / "robustness.json").write_text(json.dumps(table, indent=2, default=str) + "\n")
    return path


def main(argv: list[str] | None = None) -> int:  # pragma: no cover - thin CLI
    """``python -m cosim.campaign.report DIR``."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m cosim.campaign.report DIR", file=sys.stderr)
        return 2
    print(write_report(args[0]))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())

"""Markdown report of the paper experiment: settings, metrics table, claims, figures."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .metrics import METRIC_KEYS

__all__ = ["metrics_table_markdown", "write_report"]

_METRIC_LABELS = {
    "rms_e": "RMS e [0,T]",
    "rms_e_ss": "RMS e ss",
    "max_e_ss": "max abs e ss",
    "iae": "IAE",
    "tv_u": "TV u",
    "tv_u_per_s_ss": "TV u /s ss",
    "peak_u": "peak abs u",
    "chattering_ss": "chatter ss",
}


def _fmt(v: float) -> str:
    if v != v:  # NaN
        return "nan"
    a = abs(v)
    if a == 0.0:
        return "0"
    if a >= 1e4 or a < 1e-3:
        return f"{v:.3e}"
    return f"{v:.4g}"


def metrics_table_markdown(metrics: Mapping[str, Mapping[str, Any]]) -> str:
    """A markdown table: one row per run and joint, one column per metric (+ wall time)."""
    keys = [k for k in METRIC_KEYS]
    header = "| run | joint | " + " | ".join(_METRIC_LABELS[k] for k in keys) + " | wall (s) |"
    sep = "|" + "---|" * (len(keys) + 3)
    lines = [header, sep]
    for name, m in metrics.items():
        if not all(k in m for k in keys):
            lines.append(f"| {name} | - | " + " | ".join("-" for _ in keys)
                         + f" | {_fmt(m.get('wall_s', float('nan')))} |")
            continue
        n_joints = len(m[keys[0]])
        for j in range(n_joints):
            cells = " | ".join(_fmt(m[k][j]) for k in keys)
            wall = _fmt(m.get("wall_s", float("nan"))) if j == 0 else ""
            lines.append(f"| {name} | {j + 1} | {cells} | {wall} |")
    return "\n".join(lines)


def write_report(
    path: str | Path,
    metrics: Mapping[str, Mapping[str, Any]],
    figures: Sequence[tuple[Path, str]],
    settings: Mapping[str, Any],
    claims: Sequence[tuple[str, bool, str]] = (),
    csv_files: Mapping[str, Path] | None = None,
    beyond: Mapping[str, Mapping[str, Any]] | None = None,
    beyond_claims: Sequence[tuple[str, bool, str]] = (),
) -> Path:
    """Write ``report.md`` with the settings, the metrics table, the claims and the figures.

    ``beyond`` (metrics of the presets beyond the paper) and ``beyond_claims`` get a section of
    their own right after the paper's metrics table, marked as this project's and not the
    paper's.

    Figure and CSV links are relative to the report's folder.
    """
    path = Path(path)
    base = path.parent
    mode = settings.get("co-simulation", "in-process (no FMI)")
    out = [f"# IT2-AFSTC paper experiment ({mode})", ""]
    out.append("## Settings")
    out.append("")
    for k, v in settings.items():
        out.append(f"- **{k}**: {v}")
    out.append("")
    out.append("## Metrics")
    out.append("")
    out.append(
        "Per joint (DESIGN.md section 3). *ss* = steady-state window, samples with "
        f"t_k >= {settings.get('steady state from (s)', '?')} s; IAE = h sum |e_k|; TV = "
        "sum |u_k+1 - u_k|; chatter = RMS over the window of u high-passed (2nd-order "
        "Butterworth, 10 Hz, filtfilt over the whole record)."
    )
    out.append("")
    out.append(metrics_table_markdown(metrics))
    out.append("")
    failed = {n: m for n, m in metrics.items() if m.get("status", "ok") != "ok"}
    if failed:
        out.append("**Failed runs:** " + "; ".join(
            f"{n}: {m.get('error')}" for n, m in failed.items()))
        out.append("")
    if beyond:
        out.append("## Beyond the paper: this project's presets (not the paper's)")
        out.append("")
        out.append("Beside the paper's runs above: same plant, reference and settings; the "
                   "controllers are IT2-AFSTC with options this project adds (issue 13; "
                   "`fmu_controller.config.paper_config`). They are **not** part of the "
                   "paper's experiment nor of its claims below (`cosim paper --no-presets` "
                   "leaves them out).")
        out.append("")
        out.append(metrics_table_markdown(beyond))
        out.append("")
        if beyond_claims:
            out.append("| target (beyond the paper) | holds | numbers |")
            out.append("|---|---|---|")
            for text, holds, detail in beyond_claims:
                out.append(f"| {text} | {'yes' if holds else '**NO**'} | {detail} |")
            out.append("")
    if claims:
        out.append("## The paper's claims")
        out.append("")
        out.append("| claim | holds | numbers |")
        out.append("|---|---|---|")
        for text, holds, detail in claims:
            out.append(f"| {text} | {'yes' if holds else '**NO**'} | {detail} |")
        out.append("")
    if csv_files:
        out.append("## Trajectories")
        out.append("")
        for name, p in csv_files.items():
            out.append(f"- {name}: [{Path(p).name}]({_rel(p, base)})")
        out.append("")
    if figures:
        out.append("## Figures")
        out.append("")
        for p, caption in figures:
            out.append(f"### {caption}")
            out.append("")
            out.append(f"![{caption}]({_rel(p, base)})")
            out.append("")
    path.write_text("\n".join(out))
    return path


def _rel(p: str | Path, base: Path) -> str:
    try:
        return Path(os.path.relpath(Path(p), base)).as_posix()
    except ValueError:
        return Path(p).as_posix()

"""Figures of the paper experiment (Figs 7-22) from recorded trajectories, as PNG files.

Uses matplotlib's object API with the Agg canvas (no pyplot, no global backend switch), so it is
safe in headless runs and in threads.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = ["FIGURES", "plot_paper_figures"]

_COLORS = {
    "IT2-AFSTC": "tab:blue",
    "FSTC": "tab:orange",
    "FSMC": "tab:green",
    "FSTC-high": "tab:red",
    "FSMC-high": "tab:purple",
}

_BASE = ("IT2-AFSTC", "FSTC", "FSMC")
_HIGH = ("IT2-AFSTC", "FSTC-high", "FSMC-high")

# (file stem, kind, joint index, runs, caption); kind: "e" error, "q" angle vs reference,
# "u" control (first run solid, others thin background)
FIGURES: tuple[tuple[str, str, int, tuple[str, ...], str], ...] = (
    ("fig07_e1", "e", 0, _BASE, "Fig. 7: tracking error e1 (rad) of the three controllers"),
    ("fig08_e2", "e", 1, _BASE, "Fig. 8: tracking error e2 (rad) of the three controllers"),
    ("fig09_q1", "q", 0, _BASE, "Fig. 9: angle q1 and its reference q1d (rad)"),
    ("fig10_q2", "q", 1, _BASE, "Fig. 10: angle q2 and its reference q2d (rad)"),
    ("fig11_u1_IT2-AFSTC", "u", 0, ("IT2-AFSTC",), "Fig. 11: control u1 (N.m) of IT2-AFSTC"),
    ("fig12_u1_FSTC", "u", 0, ("FSTC",), "Fig. 12: control U1 (N.m) of FSTC"),
    ("fig13_u1_FSMC", "u", 0, ("FSMC",), "Fig. 13: control V1 (N.m) of FSMC"),
    ("fig14_u2_IT2-AFSTC", "u", 1, ("IT2-AFSTC",), "Fig. 14: control u2 (N.m) of IT2-AFSTC"),
    ("fig15_u2_FSTC", "u", 1, ("FSTC",), "Fig. 15: control U2 (N.m) of FSTC"),
    ("fig16_u2_FSMC", "u", 1, ("FSMC",), "Fig. 16: control V2 (N.m) of FSMC"),
    ("fig17_e1_high", "e", 0, _HIGH + ("FSTC", "FSMC"),
     "Fig. 17: e1 (rad) with the high gains alpha=(7,8), beta=(12,15), mu=(5,7) "
     "(base FSTC/FSMC dotted)"),
    ("fig18_e2_high", "e", 1, _HIGH + ("FSTC", "FSMC"),
     "Fig. 18: e2 (rad) with the high gains (base FSTC/FSMC dotted)"),
    ("fig19_u1_FSTC-high", "u", 0, ("FSTC-high", "FSTC"),
     "Fig. 19: U1 (N.m) of FSTC-high, alpha=(7,8), beta=(12,15) (base FSTC in grey)"),
    ("fig20_u2_FSTC-high", "u", 1, ("FSTC-high", "FSTC"),
     "Fig. 20: U2 (N.m) of FSTC-high (base FSTC in grey)"),
    ("fig21_u1_FSMC-high", "u", 0, ("FSMC-high", "FSMC"),
     "Fig. 21: V1 (N.m) of FSMC-high, mu=(5,7) (base FSMC in grey)"),
    ("fig22_u2_FSMC-high", "u", 1, ("FSMC-high", "FSMC"),
     "Fig. 22: V2 (N.m) of FSMC-high (base FSMC in grey)"),
)


def _new_figure() -> tuple[Figure, Any]:
    fig = Figure(figsize=(8.0, 3.6), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.grid(True, alpha=0.3)
    ax.set_xlabel("t (s)")
    return fig, ax


def _plot_one(kind: str, j: int, names: Sequence[str], trajs: Mapping[str, Any], ax) -> None:
    sym = f"[{j + 1}]"
    if kind == "e":
        for i, n in enumerate(names):
            tr = trajs[n]
            background = i >= 3
            ax.plot(tr.time, tr.e[:, j], color=_COLORS.get(n), lw=0.8 if background else 1.2,
                    ls=":" if background else "-", label=n)
        ax.set_ylabel(f"e{sym} (rad)")
    elif kind == "q":
        first = trajs[names[0]]
        ax.plot(first.time, first.q_ref[:, j], color="k", lw=1.6, ls="--", label=f"q_ref{sym}")
        for n in names:
            tr = trajs[n]
            ax.plot(tr.time, tr.q[:, j], color=_COLORS.get(n), lw=1.1, label=f"q{sym} {n}")
        ax.set_ylabel(f"q{sym} (rad)")
    else:  # control
        for i, n in enumerate(reversed(names)):
            tr = trajs[n]
            main = i == len(names) - 1
            ax.plot(tr.time, tr.u[:, j], color=_COLORS.get(n) if main else "0.6",
                    lw=0.9 if main else 0.7, label=n, zorder=3 if main else 2)
        ax.set_ylabel(f"u{sym} (N.m)")
    ax.legend(loc="upper right", fontsize=8)


def plot_paper_figures(trajs: Mapping[str, Any], out_dir: str | Path,
                       dpi: int = 110) -> list[tuple[Path, str]]:
    """Write the paper's Figs 7-22 as PNG files; figures whose runs are missing are skipped.

    Parameters
    ----------
    trajs : mapping of run name -> :class:`cosim.study.inprocess.Trajectory`
        Runs named as in :data:`cosim.study.experiments.PAPER_RUNS`.
    out_dir : path
        Folder for the PNG files (created).
    dpi : int
        Resolution.

    Returns
    -------
    list of (path, caption)
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for stem, kind, j, names, caption in FIGURES:
        if not all(n in trajs and len(trajs[n]) > 0 for n in names):
            continue
        fig, ax = _new_figure()
        _plot_one(kind, j, names, trajs, ax)
        ax.set_title(caption, fontsize=9)
        fig.tight_layout()
        path = out / f"{stem}.png"
        fig.savefig(path, dpi=dpi)
        written.append((path, caption))
    return written

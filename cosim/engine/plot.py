"""The figures of ``cosim plot``: one panel per variable, or each output over its reference
with the error beside it (``--overlay``).

An output ``Comp.NAME`` (or ``Comp.NAME[i]``) pairs with the recorded ``Other.NAME_ref`` (or
``Other.NAME_ref[i]``) of any component: ``Plant.theta`` with ``Reference.theta_ref``,
``Arm.q[2]`` with ``Reference.q_ref[2]``. Figures are built with matplotlib's Agg backend and
written whole or not at all (a temporary name, then a rename).
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["MAX_PANELS", "reference_pairs", "panels_figure", "overlay_figure", "save_png"]

#: Most variables (or output/reference pairs) one figure shows.
MAX_PANELS = 12
_NAME = re.compile(r"^(?P<comp>[^.]+)\.(?P<base>.+?)(?P<index>\[[0-9, ]+\])?$")


def reference_pairs(names: list[str], wanted: list[str] | None = None) -> list[tuple[str, str]]:
    """``(output, reference)`` column pairs of a result, in the order of ``names``.

    Parameters
    ----------
    names : list of str
        The result's columns (``time`` excluded).
    wanted : list of str, optional
        Only these outputs; each must have a reference (ValueError naming it otherwise).

    Returns
    -------
    list of (str, str)
    """
    refs: dict[str, str] = {}
    for n in names:
        m = _NAME.match(n)
        if m and m["base"].endswith("_ref"):
            refs.setdefault(m["base"][:-4] + (m["index"] or ""), n)
    pairs = []
    for n in names:
        m = _NAME.match(n)
        if m and not m["base"].endswith("_ref"):
            key = m["base"] + (m["index"] or "")
            if key in refs:
                pairs.append((n, refs[key]))
    if wanted:
        found = dict(pairs)
        missing = [w for w in wanted if w not in found]
        if missing:
            have = ", ".join(p for p, _ in pairs) or "none"
            raise ValueError(f"--overlay: {missing[0]!r} has no recorded reference "
                             f"(an output NAME pairs with a column X.NAME_ref; outputs with "
                             f"one: {have})")
        pairs = [(w, found[w]) for w in wanted]
    return pairs


def panels_figure(data: np.ndarray, variables: list[str]) -> Any:
    """One panel per variable over a shared time axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(variables), 1, sharex=True, squeeze=False,
                             figsize=(8, 1.8 * len(variables) + 0.6))
    for ax, v in zip(axes[:, 0], variables):
        ax.plot(data["time"], data[v], lw=0.8)
        ax.set_ylabel(v, fontsize=8)
        ax.grid(True, lw=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    fig.tight_layout()
    return fig


def overlay_figure(data: np.ndarray, pairs: list[tuple[str, str]]) -> Any:
    """One row per pair: the output over its reference (left), the error output - reference
    with its largest magnitude (right)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(pairs), 2, sharex=True, squeeze=False,
                             figsize=(11, 2.0 * len(pairs) + 0.8))
    t = data["time"]
    for (ax, ax_e), (out, ref) in zip(axes, pairs):
        ax.plot(t, data[ref], lw=1.2, ls="--", color="0.4", label=ref)
        ax.plot(t, data[out], lw=0.8, color="C0", label=out)
        ax.set_ylabel(out.split(".", 1)[1], fontsize=8)
        ax.legend(fontsize=7, loc="best")
        ax.grid(True, lw=0.3)
        err = np.asarray(data[out], float) - np.asarray(data[ref], float)
        ax_e.plot(t, err, lw=0.8, color="C3")
        peak = float(np.max(np.abs(err))) if err.size else 0.0
        ax_e.set_title(f"{out} - {ref}: max |e| = {peak:.3g}", fontsize=8)
        ax_e.set_ylabel("error", fontsize=8)
        ax_e.grid(True, lw=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    fig.tight_layout()
    return fig


def save_png(fig: Any, out: str | os.PathLike) -> Path:
    """Write ``fig`` to ``out`` (PNG) under a temporary name, then rename; close it."""
    import matplotlib.pyplot as plt

    path = Path(out)
    if path.is_dir():
        plt.close(fig)
        raise ValueError(f"--out {path}: is a folder, expected a .png file name")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp.png")
    try:
        fig.savefig(tmp, dpi=120)
        os.replace(tmp, path)
    finally:
        plt.close(fig)
        if tmp.exists():
            tmp.unlink()
    return path

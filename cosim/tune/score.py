"""The robust objective: a controller's runs over the draws against the goal.

Per draw, against the baseline's run on the same draw (same plant, same noise seed):

* tracking ``T_d = max_i rms_e_ss_i / rms_e_ss_i(baseline)`` (every channel must improve);
* chattering ``C_d = max_i max(chattering_ss_i / baseline's, tv_u_per_s_ss_i / baseline's)``
  (the high-passed control and its total variation per second, every channel);

or, for absolute goals, ``T_d = max_i rms_e_ss_i`` and ``C_d = max_i max(chattering_ss_i /
chattering, tv_u_per_s_ss_i / tv_per_s)``. Each is normalised by its target (``1 /
tracking_ratio``; the chattering ratios by ``chattering_ratio`` and the TV ratios by
``tv_ratio``, which defaults to ``chattering_ratio``; ``rms_e_ss``; 1), so a draw meets the goal
when it is bounded and both are at most 1; ``C_d`` itself stays the larger raw ratio. Over
the draws the robust value is the ``quantile`` (1 = the worst draw), never the mean. The
scalar the optimiser minimises is ``log10 T_q + penalty * max(0, log10 C_q)``: tracking, with
the chattering bound as a penalty.
A draw that diverged or failed counts as +inf (the objective is then :data:`FAILED`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .spec import Goal

__all__ = ["DRAW_KEYS", "FAILED", "draw_measures", "robust", "score_trial"]

#: Per-channel metrics kept for each draw (trials.csv, the study's records).
DRAW_KEYS = ("rms_e_ss", "chattering_ss", "tv_u_per_s_ss")
#: Objective of a trial with a diverged or failed draw (finite: optuna's samplers need it).
FAILED = 1e3


def _ratio(a: float, b: float) -> float:
    if not (math.isfinite(a) and math.isfinite(b)):
        return math.inf
    if b <= 0.0:
        return 1.0 if a <= 0.0 else math.inf
    return a / b


def _channels(row: Mapping[str, Any], key: str, n: int) -> list[float]:
    out = []
    for i in range(1, n + 1):
        v = row.get(f"{key}[{i}]")
        out.append(float(v) if isinstance(v, (int, float)) else math.nan)
    return out


def draw_measures(row: Mapping[str, Any], base: Mapping[str, Any] | None, goal: Goal,
                  n: int) -> dict[str, Any]:
    """The tracking and chattering measures of one run (``row``, a flattened campaign row)
    against the baseline's run on the same draw (``base``; None for an absolute goal).

    Returns ``tracking``, ``chattering`` (raw: ratios to the baseline, or the absolute
    values), ``t_norm``, ``c_norm`` (divided by the targets), ``met`` and ``status``."""
    status = str(row.get("status", "failed"))
    out: dict[str, Any] = {"status": status}
    e = _channels(row, "rms_e_ss", n)
    c = _channels(row, "chattering_ss", n)
    tv = _channels(row, "tv_u_per_s_ss", n)
    for k, v in zip(DRAW_KEYS, (e, c, tv)):
        out[k] = v
    if status in ("diverged", "failed"):
        out.update(tracking=math.inf, chattering=math.inf, t_norm=math.inf,
                   c_norm=math.inf, met=False)
        return out
    if goal.relative:
        if base is None or base.get("status") in ("diverged", "failed"):
            # no baseline on this draw: no ratio (left out of the quantiles)
            out.update(tracking=math.nan, chattering=math.nan, t_norm=math.nan,
                       c_norm=math.nan, met=False)
            return out
        be = _channels(base, "rms_e_ss", n)
        bc = _channels(base, "chattering_ss", n)
        btv = _channels(base, "tv_u_per_s_ss", n)
        t = max(_ratio(a, b) for a, b in zip(e, be))
        rc = [_ratio(a, b) for a, b in zip(c, bc)]
        rtv = [_ratio(x, y) for x, y in zip(tv, btv)]
        ch = max(max(a, b) for a, b in zip(rc, rtv))
        t_norm = t * float(goal.tracking_ratio)
        c_norm = max(max(rc) / float(goal.chattering_ratio), max(rtv) / float(goal.tv_ratio))
    else:
        t = max(e)
        bounds = [(c, goal.chattering), (tv, goal.tv_per_s)]
        parts = [x / float(b) for vals, b in bounds if b for x in vals]
        ch = max(parts) if parts else 0.0
        t_norm = t / float(goal.rms_e_ss)
        c_norm = ch
    t_norm = t_norm if math.isfinite(t_norm) else math.inf
    c_norm = c_norm if math.isfinite(c_norm) else math.inf
    out.update(tracking=t, chattering=ch, t_norm=t_norm, c_norm=c_norm,
               met=status == "bounded" and t_norm <= 1.0 and c_norm <= 1.0)
    return out


def robust(values: Sequence[float], q: float) -> float:
    """The ``q`` quantile of ``values`` as an order statistic (``inverted_cdf``: an actual
    draw's value, +inf kept), NaN left out; +inf when nothing is left."""
    a = np.asarray([v for v in values if not math.isnan(v)], dtype=float)
    if a.size == 0:
        return math.inf
    return float(np.quantile(a, q, method="inverted_cdf"))


def score_trial(measures: Sequence[Mapping[str, Any]], goal: Goal) -> dict[str, Any]:
    """The robust values of a trial over its draws and its objective (module docstring)."""
    q = goal.quantile
    t = robust([m["tracking"] for m in measures], q)
    c = robust([m["chattering"] for m in measures], q)
    tn = robust([m["t_norm"] for m in measures], q)
    cn = robust([m["c_norm"] for m in measures], q)
    met = sum(1 for m in measures if m["met"])
    if not (math.isfinite(tn) and math.isfinite(cn)) or tn <= 0:
        objective = FAILED
    else:
        objective = math.log10(tn) + goal.penalty * max(0.0, math.log10(cn) if cn > 0
                                                        else 0.0)
    return {"tracking": t, "chattering": c, "t_norm": tn, "c_norm": cn,
            "objective": float(min(objective, FAILED)), "goal_met": tn <= 1.0 and cn <= 1.0,
            "draws_met": met, "draws": len(measures)}

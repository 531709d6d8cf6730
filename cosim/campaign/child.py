"""The campaign's side of the crash-isolating co-simulation child.

Every dask worker runs its co-simulations in a child (``python -c "from
cosim.campaign.child import child_main; child_main()"``) that keeps its ``Master`` objects;
the process handle, the pipe protocol and dying with the parent are the engine's
(:mod:`cosim.engine.isolate`: :class:`Child`, :class:`ChildDied`). The child side
(:func:`child_main`) warms systems up, simulates one run and classifies it into a row, writing
the period and component it is in to the parent's progress page (so a crash or a hang still
gives a row with the time reached and the component that was running). After
a failed row the worker replaces its child (:mod:`cosim.campaign.execute`), so an FMU that
returned fmi2Fatal (and may not be called again in that process) never fails later runs.
"""

from __future__ import annotations

import math
import os
import pickle
import struct
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..engine.isolate import (
    THREAD_ENV,
    Child,
    ChildDied,
    die_with_parent,
    map_progress,
    signal_name,
)
from ..engine.isolate import send_msg as _send

__all__ = ["THREAD_ENV", "Child", "ChildDied", "child_main", "signal_name"]


def child_main() -> None:
    """Entry point of the co-simulation child: answer run requests on a private pipe."""
    die_with_parent()
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # anything an FMU prints goes to stderr, never into the protocol
    sys.stdout = sys.stderr
    inp = sys.stdin.buffer
    masters: dict[str, Any] = {}
    pages: dict[str, Any] = {}
    while True:
        head = inp.read(8)
        if len(head) < 8:
            return
        msg = pickle.loads(inp.read(struct.unpack("<Q", head)[0]))
        try:
            if msg.get("cmd") == "warm":
                _send(out, _warm(msg, masters))
                continue
            progress = None
            if msg.get("progress"):
                if msg["progress"] not in pages:
                    pages[msg["progress"]] = map_progress(msg["progress"])
                progress = pages[msg["progress"]]
            row = _simulate(msg, masters, out, progress)
        except Exception as e:  # a bug or an unexpected error: a failed row, not a dead child
            row = {"status": "failed", "error": f"{type(e).__name__}: {e}".splitlines()[0],
                   "t_end": math.nan, "steps": 0, "sim_s": math.nan, "metrics": None,
                   "log": ""}
        _send(out, row)


def _warm(msg: dict[str, Any], masters: dict[str, Any]) -> dict[str, Any]:
    """Import the run-time modules and build a Master per system (inside the child)."""
    import scipy.signal  # noqa: F401  (the metrics import it at their first call: ~1 s)

    from ..engine.master import MasterError
    from ..study.metrics import compute_metrics  # noqa: F401

    errors = {}
    for sm in msg["systems"]:
        try:
            _master_for({**sm, "settings": msg["settings"]}, masters)
        except MasterError as e:
            errors[sm["system_key"]] = str(e).splitlines()[0]
    return {"warm": True, "errors": errors}


def _master_for(msg: dict[str, Any], masters: dict[str, Any]) -> Any:
    from ..engine.master import Master
    from ..engine.ssp import System

    key = msg["system_key"]
    master = masters.get(key)
    if master is None:
        s = msg["settings"]
        system = System(name=msg["name"], components={c: Path(p) for c, p in
                                                      msg["components"].items()},
                        connections=msg["connections"], parameters=dict(msg["parameters"]),
                        start_time=msg["start_time"], stop_time=s["stop_time"])
        master = Master(system, step=s["step"], algorithm=s["algorithm"])
        masters[key] = master
    return master


def _simulate(msg: dict[str, Any], masters: dict[str, Any], out: Any = None,
              progress: Any = None) -> dict[str, Any]:
    """Run one co-simulation and classify it (runs inside the child process).

    With ``out`` (the pipe to the parent) a ``start`` message (the master's order, start
    time and step) goes first, and ``progress`` (the parent's page, :func:`map_progress`)
    is written at every period, so the parent names the component and the time reached
    when the process dies."""
    from ..engine.master import MasterError

    s = msg["settings"]
    row: dict[str, Any] = {"metrics": None, "log": "", "error": "", "t_end": math.nan,
                           "steps": 0, "sim_s": math.nan}
    try:
        master = _master_for(msg, masters)
    except MasterError as e:
        row.update(status="failed", error=str(e).splitlines()[0])
        return row
    from .spec import metric_terms

    record = list(dict.fromkeys(v for e in [*s["error"], *s["control"], *s["state"]]
                                for v in metric_terms(e)))
    if out is not None:
        _send(out, {"type": "start", "order": list(master.order),
                    "t0": float(msg["start_time"] or 0.0), "step": float(master.step)})
    t0 = time.perf_counter()
    try:
        # a run whose state leaves [-diverge, diverge] stops there (classified diverged below)
        res = master.run(stop_time=s["stop_time"], params=msg["params"], record=record,
                         quiet=True, stop_if={v: s["diverge"] for v in s["state"]
                                                  if " - " not in v},
                         progress=progress)
    except MasterError as e:
        row.update(status="failed", error=str(e).splitlines()[0],
                   sim_s=time.perf_counter() - t0)
        return row
    row["sim_s"] = time.perf_counter() - t0
    row["steps"] = int(res.steps)
    return _classify(res, s, row)


def _classify(res: Any, s: Mapping[str, Any], row: dict[str, Any]) -> dict[str, Any]:
    """Status and metrics of one finished (or failed) master run."""
    from ..engine.results import sample_aligned
    from ..study.metrics import compute_metrics

    data = res.data
    h = float(s["step"])
    t_stop = float(s["stop_time"])
    states = np.column_stack([_column(data, v) for v in s["state"]]) if s["state"] else None
    row["t_end"] = float(data["time"][-1]) if len(data) else 0.0
    if states is not None and len(states):
        bad = ~np.isfinite(states) | (np.abs(states) > s["diverge"])
        if bad.any():
            k = int(np.argmax(bad.any(axis=1)))
            row.update(status="diverged", t_end=float(data["time"][k]),
                       error=f"|state| > {s['diverge']:g} or non-finite at "
                             f"t={float(data['time'][k]):.6g}")
            return row
    if not res.ok:
        fail = res.failure or {}
        first = (res.error or "failed").splitlines()[0]
        row["t_end"] = float(fail.get("time", row["t_end"]))
        if fail.get("status") == "NaN/inf":
            row.update(status="diverged", error=first)
        else:
            row.update(status="failed", error=first, log="\n".join(fail.get("log") or []))
        return row
    al = sample_aligned(data, s["sampled"])
    e = np.column_stack([_column(al, v) for v in s["error"]])
    u = np.column_stack([_column(al, v) for v in s["control"]])
    t = al["time"]
    if not (np.isfinite(e).all() and np.isfinite(u).all()):
        row.update(status="diverged", error="non-finite error or control")
        return row
    row["metrics"] = compute_metrics(t, e, u, h, s["ss_start"])
    window = t >= 0.25 * t_stop - 1e-9 * h
    peak = float(np.abs(e[window]).max()) if window.any() else math.inf
    row["status"] = "bounded" if peak < s["bound"] else "unbounded"
    return row


def _column(data: Any, entry: str) -> np.ndarray:
    """The column of a ``[metrics]`` entry: a variable, or the difference ``A.x - B.y``."""
    from .spec import metric_terms

    terms = metric_terms(entry)
    col = np.asarray(data[terms[0]], dtype=float)
    return col - np.asarray(data[terms[1]], dtype=float) if len(terms) == 2 else col

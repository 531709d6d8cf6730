"""The crash-isolating co-simulation child process and its pipe protocol.

Every dask worker runs its co-simulations in one long-lived child (``python -c "from
cosim.campaign.child import child_main; child_main()"``) that keeps its ``Master`` objects.
Messages are pickles framed by an 8-byte little-endian length on the child's stdin/stdout
(an FMU's prints go to stderr). :class:`Child` is the worker's handle (start, call with a
deadline, kill); a dead or timed-out child raises :class:`ChildDied`. The child side
(:func:`child_main`) warms systems up, simulates one run and classifies it into a row.
"""

from __future__ import annotations

import math
import os
import pickle
import select
import signal
import struct
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["THREAD_ENV", "Child", "ChildDied", "child_main", "signal_name"]

#: One BLAS/OpenMP thread per co-simulation process (the workers are the parallelism).
THREAD_ENV = {k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                                "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS")}


class ChildDied(Exception):
    def __init__(self, code: int | None, tail: str, timeout: bool = False):
        super().__init__(code)
        self.code, self.tail, self.timeout = code, tail, timeout


def _send(f: Any, obj: Any) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    f.write(struct.pack("<Q", len(data)) + data)
    f.flush()


def _recv_exact(fd: int, n: int, deadline: float | None) -> bytes | None:
    buf = bytearray()
    while len(buf) < n:
        if deadline is not None:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError
            r, _, _ = select.select([fd], [], [], left)
            if not r:
                raise TimeoutError
        chunk = os.read(fd, n - len(buf))
        if not chunk:
            return None
        buf += chunk
    return bytes(buf)


class Child:
    """A long-lived co-simulation process (one per dask worker)."""

    def __init__(self, workdir: str):
        self.workdir = workdir
        fd, self.errpath = tempfile.mkstemp(prefix="cosim-child-", suffix=".log", dir=workdir)
        os.close(fd)
        self.err = open(self.errpath, "ab")  # O_APPEND: truncation between runs is safe
        env = dict(os.environ)
        env.update(THREAD_ENV)
        env["PYTHONUNBUFFERED"] = "1"
        env["PYTHONFAULTHANDLER"] = "1"
        self.proc = subprocess.Popen(
            [sys.executable, "-c", "from cosim.campaign.child import child_main; child_main()"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self.err, cwd=workdir,
            env=env)

    def tail(self, n: int = 4000) -> str:
        try:
            with open(self.errpath, "rb") as f:
                f.seek(0, 2)
                size = f.tell()
                f.seek(max(0, size - n))
                return f.read().decode("utf-8", "replace")
        except OSError:
            return ""

    def call(self, msg: Any, timeout: float | None) -> Any:
        try:
            self.err.truncate(0)
        except OSError:
            pass
        try:
            _send(self.proc.stdin, msg)
            deadline = None if timeout is None else time.monotonic() + timeout
            fd = self.proc.stdout.fileno()
            head = _recv_exact(fd, 8, deadline)
            body = None if head is None else _recv_exact(fd, struct.unpack("<Q", head)[0],
                                                         deadline)
        except TimeoutError:
            self.kill()
            raise ChildDied(None, self.tail(), timeout=True) from None
        except (BrokenPipeError, OSError):
            body = None
        if body is None:
            code = self.proc.wait()
            raise ChildDied(code, self.tail())
        return pickle.loads(body)

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()

    def close(self) -> None:
        try:
            if self.proc.poll() is None:
                self.proc.stdin.close()
                try:
                    self.proc.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    self.kill()
        finally:
            self.err.close()
            try:
                os.unlink(self.errpath)
            except OSError:
                pass


def signal_name(code: int | None) -> str:
    """``"signal SIGSEGV"``, ``"exit code 3"`` or ``"unknown"`` for a child's return code."""
    if code is None:
        return "unknown"
    if code < 0:
        try:
            return f"signal {signal.Signals(-code).name}"
        except ValueError:
            return f"signal {-code}"
    return f"exit code {code}"


def child_main() -> None:
    """Entry point of the co-simulation child: answer run requests on a private pipe."""
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # anything an FMU prints goes to stderr, never into the protocol
    sys.stdout = sys.stderr
    inp = sys.stdin.buffer
    masters: dict[str, Any] = {}
    while True:
        head = inp.read(8)
        if len(head) < 8:
            return
        msg = pickle.loads(inp.read(struct.unpack("<Q", head)[0]))
        try:
            if msg.get("cmd") == "warm":
                _send(out, _warm(msg, masters))
                continue
            row = _simulate(msg, masters)
        except Exception as e:  # a bug or an unexpected error: a failed row, not a dead child
            row = {"status": "failed", "error": f"{type(e).__name__}: {e}".splitlines()[0],
                   "t_end": math.nan, "steps": 0, "sim_s": math.nan, "metrics": None,
                   "log": ""}
        _send(out, row)


def _warm(msg: dict[str, Any], masters: dict[str, Any]) -> dict[str, Any]:
    """Import the run-time modules and build a Master per system (inside the child)."""
    from ..engine.master import MasterError
    from ..study.metrics import compute_metrics  # noqa: F401  (imports scipy.signal once)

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


def _simulate(msg: dict[str, Any], masters: dict[str, Any]) -> dict[str, Any]:
    """Run one co-simulation and classify it (runs inside the child process)."""
    from ..engine.master import MasterError

    s = msg["settings"]
    row: dict[str, Any] = {"metrics": None, "log": "", "error": "", "t_end": math.nan,
                           "steps": 0, "sim_s": math.nan}
    try:
        master = _master_for(msg, masters)
    except MasterError as e:
        row.update(status="failed", error=str(e).splitlines()[0])
        return row
    record = list(dict.fromkeys([*s["error"], *s["control"], *s["state"]]))
    t0 = time.perf_counter()
    try:
        # a run whose state leaves [-diverge, diverge] stops there (classified diverged below)
        res = master.run(stop_time=s["stop_time"], params=msg["params"], record=record,
                         quiet=True, stop_if=dict.fromkeys(s["state"], s["diverge"]))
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
    states = np.column_stack([data[v] for v in s["state"]]) if s["state"] else None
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
    e = np.column_stack([al[v] for v in s["error"]])
    u = np.column_stack([al[v] for v in s["control"]])
    t = al["time"]
    if not (np.isfinite(e).all() and np.isfinite(u).all()):
        row.update(status="diverged", error="non-finite error or control")
        return row
    row["metrics"] = compute_metrics(t, e, u, h, s["ss_start"])
    window = t >= 0.25 * t_stop - 1e-9 * h
    peak = float(np.abs(e[window]).max()) if window.any() else math.inf
    row["status"] = "bounded" if peak < s["bound"] else "unbounded"
    return row

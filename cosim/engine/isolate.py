"""Crash isolation: co-simulations in a child process whose record the parent shares.

An FMU runs in its host's process; one that aborts, segfaults, calls ``exit`` or hangs takes
that process with it. The master therefore runs in a child process (``python -c ...``) that
records into a file the parent maps (:func:`shared_record`: the master's record arrays live
there, written in place at every step at no extra cost), and writes ``[k, component]`` to a
shared page at every period (:class:`Progress`). After a crash, a hang (the parent kills the
child at the deadline) or an interruption the parent reads every row up to the last completed
communication step and names the component and the period that were running.

Framing: pickles preceded by an 8-byte little-endian length on the child's stdin/stdout (an
FMU's prints go to the child's stderr, kept in a log file whose tail the parent reports).
:class:`Child` is the parent's handle (start, send, receive with a deadline, kill); a dead or
timed-out child raises :class:`ChildDied`. Children die with their parent (Linux
``PR_SET_PDEATHSIG``, else a watchdog thread polling the parent's pid) and ignore SIGINT (a
Ctrl-C in the terminal reaches the whole process group: the parent decides and kills the
child, so no FMU call is interrupted half-way). The campaign's child
(:mod:`cosim.campaign.child`) uses the same :class:`Child` and :class:`Progress`.
"""

from __future__ import annotations

import ctypes
import math
import mmap
import os
import pickle
import select
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["THREAD_ENV", "Child", "ChildDied", "send_msg", "signal_name", "die_with_parent",
           "run_isolated", "run_child_main", "DEFAULT_TIMEOUT", "Progress", "map_progress",
           "shared_record", "read_shared_rows", "rows_done", "RunChild"]

#: One BLAS/OpenMP thread per co-simulation process.
THREAD_ENV = {k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                                "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS")}
#: Default wall-time limit of ``cosim run`` (s).
DEFAULT_TIMEOUT = 3600.0
_PARENT_ENV = "COSIM_PARENT_PID"
_MAX_MSG = 1 << 31


class ChildDied(Exception):
    """The child exited (``code``: its return code, negative for a signal) or timed out."""

    def __init__(self, code: int | None, tail: str, timeout: bool = False):
        super().__init__(code)
        self.code, self.tail, self.timeout = code, tail, timeout


def send_msg(f: Any, obj: Any) -> None:
    """Write one framed pickle to the binary file ``f``."""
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
        chunk = os.read(fd, min(n - len(buf), 1 << 24))
        if not chunk:
            return None
        buf += chunk
    return bytes(buf)


def die_with_parent() -> None:
    """In a child: exit when the parent (``$COSIM_PARENT_PID``) dies, and ignore SIGINT."""
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    except (ValueError, OSError):  # pragma: no cover - not the main thread
        pass
    try:
        parent = int(os.environ.get(_PARENT_ENV, "0"))
    except ValueError:
        parent = 0
    if parent <= 0:
        return
    done = False
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            done = libc.prctl(1, signal.SIGKILL, 0, 0, 0) == 0  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):  # pragma: no cover
            done = False
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(3)
    if not done:  # pragma: no cover - other platforms: a watchdog
        def watch() -> None:
            while True:
                time.sleep(1.0)
                if os.getppid() != parent:
                    os._exit(3)

        threading.Thread(target=watch, daemon=True).start()


class Child:
    """A co-simulation child process running ``entry`` (``"module:function"``).

    Parameters
    ----------
    workdir : str
        Its working folder (the stderr log file is created there).
    entry : str
        The function the child runs (it reads requests on stdin, answers on stdout).

    Attributes
    ----------
    progress : Progress
        A progress page in the child's temporary folder, for requests that name it.
    """

    def __init__(self, workdir: str, entry: str = "cosim.campaign.child:child_main"):
        self.workdir = workdir
        fd, self.errpath = tempfile.mkstemp(prefix="cosim-child-", suffix=".log", dir=workdir)
        os.close(fd)
        self.err = open(self.errpath, "ab")  # O_APPEND: truncation between runs is safe
        # the child's temporary files (extracted FMUs) live in a folder the parent removes,
        # so a child killed at a timeout or an interruption leaves nothing behind
        self.tmpdir = tempfile.mkdtemp(prefix="cosim-child-tmp-", dir=workdir)
        self.progress = Progress(Path(self.tmpdir) / "progress")
        env = dict(os.environ)
        env["TMPDIR"] = self.tmpdir
        env.update(THREAD_ENV)
        env["PYTHONUNBUFFERED"] = "1"
        env["PYTHONFAULTHANDLER"] = "1"
        env[_PARENT_ENV] = str(os.getpid())
        module, func = entry.split(":")
        self.proc = subprocess.Popen(
            [sys.executable, "-c", f"from {module} import {func}; {func}()"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self.err, cwd=workdir,
            env=env)

    def tail(self, n: int = 4000) -> str:
        """The last ``n`` bytes the child wrote to stderr."""
        try:
            with open(self.errpath, "rb") as f:
                f.seek(0, 2)
                size = f.tell()
                f.seek(max(0, size - n))
                return f.read().decode("utf-8", "replace")
        except OSError:
            return ""

    def send(self, msg: Any) -> None:
        """Send one request; a dead child raises :class:`ChildDied`."""
        try:
            send_msg(self.proc.stdin, msg)
        except (BrokenPipeError, OSError):
            raise ChildDied(self.proc.wait(), self.tail()) from None

    def recv(self, deadline: float | None) -> Any:
        """The next message (``deadline``: ``time.monotonic()`` value; the child is killed
        when it passes)."""
        try:
            fd = self.proc.stdout.fileno()
            head = _recv_exact(fd, 8, deadline)
            size = None if head is None else struct.unpack("<Q", head)[0]
            if size is not None and size > _MAX_MSG:
                raise OSError("oversized message")
            body = None if size is None else _recv_exact(fd, size, deadline)
        except TimeoutError:
            self.kill()
            raise ChildDied(None, self.tail(), timeout=True) from None
        except OSError:
            body = None
        if body is None:
            raise ChildDied(self.proc.wait(), self.tail())
        return pickle.loads(body)

    def call(self, msg: Any, timeout: float | None) -> Any:
        """Send ``msg`` and return the reply within ``timeout`` seconds."""
        try:
            self.err.truncate(0)
        except OSError:
            pass
        self.send(msg)
        return self.recv(None if timeout is None else time.monotonic() + timeout)

    def kill(self) -> None:
        """Kill the child and reap it."""
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()

    def close(self) -> None:
        """Let the child end (stdin closed), kill it after 5 s, remove its log file."""
        try:
            if self.proc.poll() is None:
                try:
                    self.proc.stdin.close()
                except OSError:
                    pass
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
            if self.proc.poll() is None:  # pragma: no cover - only after a failed kill
                self.kill()
            shutil.rmtree(self.tmpdir, ignore_errors=True)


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


# --------------------------------------------------------------- shared progress and record

class Progress:
    """The page a child writes ``[k, unit]`` to at every period (the parent's side).

    ``k`` is the period being computed (every earlier period is complete) and ``unit`` the
    1-based index in the master's order of the component being called (0: none yet). The
    page is a 16-byte file the parent creates and reads after the child ended.
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.reset()

    def reset(self) -> None:
        """Zero the page (before a run)."""
        self.path.write_bytes(b"\0" * 16)

    def read(self) -> tuple[int, int]:
        """``(k, unit)`` as the child last wrote them (``(0, 0)`` when unreadable)."""
        try:
            k, unit = struct.unpack("<qq", self.path.read_bytes()[:16])
        except (OSError, struct.error):
            return 0, 0
        return max(0, int(k)), max(0, int(unit))


def map_progress(path: str | os.PathLike) -> Any:
    """In a child: the ``ctypes`` array of two int64 over the parent's progress page, as
    :meth:`cosim.engine.master.Master.run` takes it (``progress=``)."""
    fd = os.open(str(path), os.O_RDWR)
    try:
        mm = mmap.mmap(fd, 16)
    finally:
        os.close(fd)
    return (ctypes.c_int64 * 2).from_buffer(mm)


_KINDS = (("Real", np.float64), ("Integer", np.int32), ("Boolean", np.int32))


def shared_record(path: str | os.PathLike, announce: Callable[[dict[str, Any]], None]):
    """In a child: a ``record_buffers`` for :meth:`~cosim.engine.master.Master.run` that maps
    the record arrays into the file ``path``, so the parent reads every row the child wrote
    even after the child died. ``announce`` gets the layout message (sent to the parent)."""

    def buffers(rows: int, columns: Mapping[str, int],
                layout: Sequence[tuple[str, str, int]]) -> tuple[np.ndarray, ...]:
        offsets, off = {}, 0
        for kind, dt in _KINDS:
            offsets[kind] = off
            off += rows * int(columns.get(kind, 0)) * np.dtype(dt).itemsize
        with open(path, "w+b") as f:
            f.truncate(max(off, 1))
            mm = mmap.mmap(f.fileno(), max(off, 1))
        arrays = []
        for kind, dt in _KINDS:
            n = int(columns.get(kind, 0))
            arrays.append(np.ndarray((rows, n), dtype=dt, buffer=mm, offset=offsets[kind])
                          if n else np.zeros((rows, 0), dtype=dt))
        announce({"type": "layout", "rows": int(rows), "columns": dict(columns),
                  "offsets": offsets, "layout": [tuple(x) for x in layout]})
        return tuple(arrays)

    return buffers


def read_shared_rows(path: str | os.PathLike, layout: Mapping[str, Any], n: int, t0: float,
                     h: float, decimate: int) -> np.ndarray:
    """The first ``n`` rows of a shared record (:func:`shared_record`) as the structured
    array :meth:`~cosim.engine.master.Master.run` returns (``time`` first)."""
    rows = int(layout["rows"])
    n = max(0, min(int(n), rows))
    cols = layout["columns"]
    arrays = {}
    for kind, dt in _KINDS:
        m = int(cols.get(kind, 0))
        if m and n:
            arrays[kind] = np.memmap(path, dtype=dt, mode="r", offset=int(
                layout["offsets"][kind]), shape=(rows, m))[:n]
    dtype = [("time", np.float64)] + [
        (key, {"Real": np.float64, "Integer": np.int32}.get(kind, np.bool_))
        for key, kind, _ in layout["layout"]]
    out = np.empty(n, dtype=dtype)
    out["time"] = t0 + np.arange(n, dtype=np.float64) * decimate * h
    if n:
        for key, kind, j in layout["layout"]:
            col = arrays[kind][:, j]
            out[key] = col != 0 if kind == "Boolean" else col
    return out


# -------------------------------------------------------------------------------- cosim run

def run_isolated(
    system: str | os.PathLike,
    master_args: Mapping[str, Any],
    run_args: Mapping[str, Any],
    timeout: float | None = DEFAULT_TIMEOUT,
    on_start: Callable[[dict[str, Any]], None] | None = None,
) -> Any:
    """Run ``Master(system, **master_args).run(**run_args)`` in a child process.

    ``system`` is resolved against the caller's working folder (the child runs elsewhere).
    ``on_start`` is called with the child's start message (``order``, ``timing``: the lines
    of :meth:`~cosim.engine.master.Master.timing_report`, ...) before the first step.

    Returns
    -------
    RunResult
        As :meth:`cosim.engine.master.Master.run`. The child records into a file the parent
        maps (:func:`shared_record`), so after a crash, a kill or a timeout the result holds
        every row up to the last completed communication step. ``status`` is ``"failed"``
        also for a crash (``failure["status"]`` the signal or exit code), ``"timeout"`` when
        the run passed ``timeout`` seconds (the child is killed), ``"interrupted"`` on
        Ctrl-C / SIGTERM (the child is killed); ``failure`` names the component and the time
        that were running.

    Raises
    ------
    MasterError
        The run could not start (raised in the child, re-raised here with its message).
    """
    runner = RunChild()
    try:
        return runner.run(system, master_args, run_args, timeout, on_start)
    finally:
        runner.close()


class RunChild:
    """A ``cosim run`` child kept for several runs (``cosim paper``'s runs: the child's
    imports and loaded modules are paid once). A run that crashed, timed out, was
    interrupted or failed (an FMU may have returned fmi2Fatal) retires the child; the next
    run starts a fresh one. :meth:`run` is :func:`run_isolated`'s run; :meth:`close` ends
    the child and removes its folder."""

    def __init__(self) -> None:
        self.work = tempfile.mkdtemp(prefix="cosim-run-")
        self.progress = Progress(Path(self.work) / "progress")
        self.record_path = Path(self.work) / "record"
        self.child: Child | None = None

    def run(self, system: str | os.PathLike, master_args: Mapping[str, Any],
            run_args: Mapping[str, Any], timeout: float | None = DEFAULT_TIMEOUT,
            on_start: Callable[[dict[str, Any]], None] | None = None) -> Any:
        """One run, as :func:`run_isolated`."""
        from .master import MasterError

        if self.child is None or self.child.proc.poll() is not None:
            self._retire()
            self.child = Child(self.work, "cosim.engine.isolate:run_child_main")
        child = self.child
        self.progress.reset()
        try:
            child.err.truncate(0)
        except OSError:
            pass
        try:
            res = _run_in(child, self.progress, self.record_path, system, master_args,
                          run_args, timeout, on_start)
        except MasterError:
            raise
        except BaseException:
            self._retire()
            raise
        if not res.ok and res.status != "stopped":
            self._retire()
        return res

    def _retire(self) -> None:
        if self.child is not None:
            self.child.kill()
            self.child.close()
            self.child = None

    def close(self) -> None:
        """Kill the child (if any) and remove the run folder."""
        try:
            self._retire()
        finally:
            shutil.rmtree(self.work, ignore_errors=True)


def _run_in(child: Child, progress: Progress, record_path: Path, system: str | os.PathLike,
            master_args: Mapping[str, Any], run_args: Mapping[str, Any],
            timeout: float | None, on_start: Callable[[dict[str, Any]], None] | None) -> Any:
    from .master import MasterError, RunResult

    state: dict[str, Any] = {"start": {}, "layout": None, "rows": 0}
    deadline = None if timeout is None else time.monotonic() + float(timeout)
    decimate = int(run_args.get("decimate") or 1)

    def partial(status: str, what: str, tail: str, signal_text: str | None = None) -> Any:
        return _partial(RunResult, state, progress, record_path, decimate, status, what, tail,
                        signal_text)

    try:
        child.send({"system": os.path.abspath(os.fspath(system)), "master": dict(master_args),
                    "run": dict(run_args), "progress": str(progress.path),
                    "record": str(record_path)})
        while True:
            try:
                msg = child.recv(deadline)
                kind = msg.get("type")
                if kind == "rows":  # the common message: a signal here keeps the rows too
                    state["rows"] = int(msg["n"])
                    continue
            except KeyboardInterrupt:
                child.kill()
                return partial("interrupted", "interrupted (Ctrl-C or SIGTERM)", child.tail())
            if kind == "start":
                state["start"] = msg
                if on_start is not None:
                    on_start(msg)
            elif kind == "layout":
                state["layout"] = msg
            elif kind == "error":
                raise MasterError(msg["message"])
            elif kind == "done":
                res = msg["result"]
                if state["layout"] is not None:
                    res.data = _rows(state, record_path, msg["rows"], decimate)
                return res
    except ChildDied as e:
        if e.timeout:
            return partial("timeout",
                           f"the run exceeded its time limit of {timeout:g} s and was killed",
                           e.tail)
        return partial("failed",
                       f"the FMU crashed the co-simulation process ({signal_name(e.code)})",
                       e.tail, signal_name(e.code))


def _rows(state: Mapping[str, Any], record_path: Path, n: int, decimate: int) -> np.ndarray:
    start = state["start"]
    return read_shared_rows(record_path, state["layout"], n, float(start.get("t0", 0.0)),
                            float(start.get("step", 0.0)), decimate)


def rows_done(k: int, decimate: int, streamed: int) -> int:
    """Rows complete when a child died computing period ``k`` (row 0 and one row per
    ``decimate`` completed periods), or more when the child said so (``streamed``)."""
    return max(int(streamed), 1 + int(k) // max(1, int(decimate))) if streamed else 0


def _partial(result_cls: Any, state: Mapping[str, Any], progress: Progress, record_path: Path,
             decimate: int, status: str, what: str, tail: str,
             signal_text: str | None = None) -> Any:
    """The result of a child that did not finish: its rows, and where it stopped."""
    k, unit = progress.read()
    start = state["start"]
    order = list(start.get("order", ()))
    comp = order[unit - 1] if 0 < unit <= len(order) else None
    t0, h = float(start.get("t0", 0.0)), float(start.get("step", 0.0))
    t = t0 + k * h if start else math.nan
    where = (f"component {comp}" if comp else "the co-simulation") + \
        (f" in the step from t={t:.9g}" if start and unit else "")
    lines = [ln for ln in tail.splitlines() if ln.strip()][-10:]
    msg = f"{where}: {what}"
    if lines:
        msg += "\n  last lines on the child's stderr:\n    " + "\n    ".join(lines)
    if state["layout"] is not None:
        data = _rows(state, record_path, rows_done(k, decimate, state["rows"]), decimate)
    else:
        data = np.empty(0, [("time", float)])
    failure = {"component": comp, "time": t, "function": "fmi2DoStep" if comp else None,
               "status": signal_text or status, "log": lines}
    return result_cls(data=data, status=status, error=msg,
                      steps=k if state["layout"] is not None else 0,
                      step_size=h, algorithm=start.get("algorithm", ""),
                      order=tuple(order), failure=failure)


def run_child_main() -> None:
    """Entry point of the ``cosim run`` child: requests one after the other (until stdin
    closes), rows into the shared record, one result each."""
    die_with_parent()
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # anything an FMU prints goes to stderr, never into the protocol
    sys.stdout = sys.stderr
    inp = sys.stdin.buffer
    pages: dict[str, Any] = {}
    while True:
        head = inp.read(8)
        if len(head) < 8:
            break
        msg = pickle.loads(inp.read(struct.unpack("<Q", head)[0]))
        if msg["progress"] not in pages:
            pages[msg["progress"]] = map_progress(msg["progress"])
        _child_run(msg, out, pages[msg["progress"]])
        out.flush()
    # FMUs built with plain pythonfmu 0.7 (users' FMUs; this project's ship their own export
    # library, which exits cleanly) finalise the interpreter from a library destructor, which
    # can abort at exit: the parent has everything, so leave without running destructors
    os._exit(0)


def _child_run(msg: Mapping[str, Any], out: Any, progress: Any) -> None:
    """One run in the child: start message, rows into the shared record, the result."""
    from .master import Master, MasterError
    from .safe_archive import ArchiveError, UnsafeXMLError
    from .ssp import SSPError

    streamed = [0]
    try:
        master = Master(msg["system"], **msg["master"])
        run = dict(msg["run"])
        t0 = master.system.start_time if run.get("start_time") is None else run["start_time"]
        send_msg(out, {"type": "start", "order": list(master.order), "t0": float(t0),
                       "step": master.step, "algorithm": master.algorithm,
                       "timing": master.timing_report()})

        def sink(rows: np.ndarray) -> None:  # about every 2000 steps: a count, no data
            streamed[0] += len(rows)
            send_msg(out, {"type": "rows", "n": streamed[0]})

        res = master.run(sink=sink, progress=progress,
                         record_buffers=shared_record(msg["record"],
                                                      lambda m: send_msg(out, m)), **run)
    except (MasterError, SSPError, ArchiveError, UnsafeXMLError, ValueError, OSError) as e:
        send_msg(out, {"type": "error", "message": str(e)})
        return
    n = len(res.data)
    res.data = res.data[:0]  # the rows are in the shared record
    send_msg(out, {"type": "done", "result": res, "rows": n})

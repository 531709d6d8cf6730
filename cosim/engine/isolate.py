"""Crash isolation: co-simulations in a child process that streams what it records.

An FMU runs in its host's process; one that aborts, segfaults, calls ``exit`` or hangs takes
that process with it. The master therefore runs in a child process (``python -c ...``) and
sends every block of recorded rows to the parent as soon as it has it; the parent keeps them,
so a crash, a hang (the parent kills the child at the deadline) or an interruption loses at
most the block in progress, and the parent names the component and the period that were
running (the child writes ``[k, component]`` to a shared page every period).

Framing: pickles preceded by an 8-byte little-endian length on the child's stdin/stdout (an
FMU's prints go to the child's stderr, kept in a log file whose tail the parent reports).
:class:`Child` is the parent's handle (start, send, receive with a deadline, kill); a dead or
timed-out child raises :class:`ChildDied`. Children die with their parent (Linux
``PR_SET_PDEATHSIG``, else a watchdog thread polling the parent's pid) and ignore SIGINT (a
Ctrl-C in the terminal reaches the whole process group: the parent decides and kills the
child, so no FMU call is interrupted half-way). The campaign's child
(:mod:`cosim.campaign.child`) uses the same :class:`Child`.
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
           "run_isolated", "run_child_main", "DEFAULT_TIMEOUT"]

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
    """

    def __init__(self, workdir: str, entry: str = "cosim.campaign.child:child_main"):
        self.workdir = workdir
        fd, self.errpath = tempfile.mkstemp(prefix="cosim-child-", suffix=".log", dir=workdir)
        os.close(fd)
        self.err = open(self.errpath, "ab")  # O_APPEND: truncation between runs is safe
        # the child's temporary files (extracted FMUs) live in a folder the parent removes,
        # so a child killed at a timeout or an interruption leaves nothing behind
        self.tmpdir = tempfile.mkdtemp(prefix="cosim-child-tmp-", dir=workdir)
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


# -------------------------------------------------------------------------------- cosim run

def run_isolated(
    system: str | os.PathLike,
    master_args: Mapping[str, Any],
    run_args: Mapping[str, Any],
    timeout: float | None = DEFAULT_TIMEOUT,
    on_start: Callable[[dict[str, Any]], None] | None = None,
) -> Any:
    """Run ``Master(system, **master_args).run(**run_args)`` in a child process.

    ``on_start`` is called with the child's start message (``order``, ``timing``: the lines
    of :meth:`~cosim.engine.master.Master.timing_report`, ...) before the first step.

    Returns
    -------
    RunResult
        As :meth:`cosim.engine.master.Master.run`, with every row the child streamed before
        it ended. ``status`` is ``"failed"`` also for a crash (``failure["status"]`` the
        signal or exit code), ``"timeout"`` when the run passed ``timeout`` seconds (the
        child is killed), ``"interrupted"`` on Ctrl-C / SIGTERM (the child is killed);
        ``failure`` names the component and the time that were running.

    Raises
    ------
    MasterError
        The run could not start (raised in the child, re-raised here with its message).
    """
    from .master import MasterError, RunResult

    work = tempfile.mkdtemp(prefix="cosim-run-")
    progress_path = Path(work) / "progress"
    progress_path.write_bytes(b"\0" * 16)
    child = Child(work, "cosim.engine.isolate:run_child_main")
    blocks: list[np.ndarray] = []
    start: dict[str, Any] = {}
    deadline = None if timeout is None else time.monotonic() + float(timeout)
    try:
        child.send({"system": str(system), "master": dict(master_args), "run": dict(run_args),
                    "progress": str(progress_path)})
        while True:
            try:
                msg = child.recv(deadline)
            except KeyboardInterrupt:
                child.kill()
                return _partial(RunResult, blocks, start, progress_path, "interrupted",
                                "interrupted (Ctrl-C or SIGTERM)", child.tail())
            kind = msg.get("type")
            if kind == "start":
                start = msg
                if on_start is not None:
                    on_start(msg)
            elif kind == "rows":
                blocks.append(msg["data"])
            elif kind == "error":
                raise MasterError(msg["message"])
            elif kind == "done":
                res = msg["result"]
                res.data = _concat(blocks, res.data)
                return res
    except ChildDied as e:
        if e.timeout:
            return _partial(RunResult, blocks, start, progress_path, "timeout",
                            f"the run exceeded its time limit of {timeout:g} s and was killed",
                            e.tail)
        return _partial(RunResult, blocks, start, progress_path, "failed",
                        f"the FMU crashed the co-simulation process ({signal_name(e.code)})",
                        e.tail, signal_name(e.code))
    finally:
        child.kill()
        child.close()
        shutil.rmtree(work, ignore_errors=True)


def _concat(blocks: Sequence[np.ndarray], empty: np.ndarray) -> np.ndarray:
    if not blocks:
        return empty
    return np.concatenate(list(blocks))


def _partial(result_cls: Any, blocks: list[np.ndarray], start: Mapping[str, Any],
             progress_path: Path, status: str, what: str, tail: str,
             signal_text: str | None = None) -> Any:
    """The result of a child that did not finish: its rows, and where it stopped."""
    try:
        k, unit = struct.unpack("<qq", progress_path.read_bytes()[:16])
    except (OSError, struct.error):
        k, unit = 0, 0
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
    data = _concat(blocks, np.empty(0, [("time", float)]))
    failure = {"component": comp, "time": t, "function": "fmi2DoStep" if comp else None,
               "status": signal_text or status, "log": lines}
    return result_cls(data=data, status=status, error=msg, steps=max(0, len(data) - 1),
                      step_size=h, algorithm=start.get("algorithm", ""),
                      order=tuple(order), failure=failure)


def run_child_main() -> None:
    """Entry point of the ``cosim run`` child: one request, rows streamed, one result."""
    die_with_parent()
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # anything an FMU prints goes to stderr, never into the protocol
    sys.stdout = sys.stderr
    inp = sys.stdin.buffer
    head = inp.read(8)
    if len(head) < 8:
        return
    msg = pickle.loads(inp.read(struct.unpack("<Q", head)[0]))
    from .master import Master, MasterError
    from .safe_archive import ArchiveError, UnsafeXMLError
    from .ssp import SSPError

    fd = os.open(msg["progress"], os.O_RDWR)
    mm = mmap.mmap(fd, 16)
    progress = (ctypes.c_int64 * 2).from_buffer(mm)
    try:
        master = Master(msg["system"], **msg["master"])
        run = dict(msg["run"])
        t0 = master.system.start_time if run.get("start_time") is None else run["start_time"]
        send_msg(out, {"type": "start", "order": list(master.order), "t0": float(t0),
                       "step": master.step, "algorithm": master.algorithm,
                       "timing": master.timing_report()})

        def sink(rows: np.ndarray) -> None:
            send_msg(out, {"type": "rows", "data": rows})

        res = master.run(sink=sink, progress=progress, **run)
    except (MasterError, SSPError, ArchiveError, UnsafeXMLError, ValueError, OSError) as e:
        send_msg(out, {"type": "error", "message": str(e)})
        return
    res.data = res.data[:0]  # the rows went in blocks already
    send_msg(out, {"type": "done", "result": res})
    out.flush()
    # FMUs built with plain pythonfmu 0.7 (users' FMUs; this project's ship their own export
    # library, which exits cleanly) finalise the interpreter from a library destructor, which
    # can abort at exit: the parent has everything, so leave without running destructors
    os._exit(0)

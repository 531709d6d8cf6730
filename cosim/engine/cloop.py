"""The per-period loop in C, for systems whose every component is a compiled FMI binary.

:func:`compile_c_loop` hands the loop of :mod:`.loopgen` to ``c/loop.c``: the same FMI calls in
the same order on the same buffers (the plan's ctypes bus and buffers, the record arrays),
described as a list of operations (set, step, get, finite-output check) plus the record and the
stop conditions, with the function pointers taken from fmpy's loaded libraries. It returns a
``loop(k0, k1, row) -> (code, k, row)`` with the Python loop's return codes, or None where it
does not apply (then the Python loop runs): a pythonfmu FMU in the system (its calls go back into
Python), a transformed Integer or Boolean connection, a record array whose rows are not
contiguous, no C compiler, ``COSIM_LOOP=python`` in the environment.

``c/loop.c`` is compiled once per source and compiler with ``cc -O2`` into a cache folder
(``$COSIM_CACHE``, else ``$XDG_CACHE_HOME/it2afstc-fmu`` or ``~/.cache/it2afstc-fmu``; a temporary
folder when that is not writable), under a name carrying the source's hash; a cached library
that another user owns is not loaded.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .plan import Plan

__all__ = ["LOOP_SOURCE", "c_loop_library", "compile_c_loop", "c_loop_applies"]

LOOP_SOURCE = Path(__file__).resolve().parent / "c" / "loop.c"
_OP_SET, _OP_STEP, _OP_GET, _OP_NAN = 0, 1, 2, 3
_VAL = {"Real": 0, "Integer": 1, "Boolean": 2}
_SET_CODE = {"Real": 0, "Integer": 4, "Boolean": 6}
_GET_CODE = {"Real": 2, "Integer": 5, "Boolean": 7}
_P = ctypes.c_void_p


class Op(ctypes.Structure):
    """``Op`` of ``c/loop.c`` (one FMI call or check)."""

    _fields_ = [("kind", ctypes.c_int), ("unit", ctypes.c_int), ("fmi", ctypes.c_int),
                ("code", ctypes.c_int), ("mult", ctypes.c_int64), ("n", ctypes.c_int64),
                ("fn", _P), ("inst", _P), ("vr", _P), ("buf", _P), ("buf_type", ctypes.c_int),
                ("idx", _P), ("src", _P), ("fac", _P), ("off", _P), ("copy_to", _P),
                ("hs", ctypes.c_double), ("event", _P), ("terminate", _P),
                ("early_return", _P), ("last_time", _P), ("values", _P)]


class Spec(ctypes.Structure):
    """``Spec`` of ``c/loop.c`` (record, stop conditions, progress word)."""

    _fields_ = [("t0", ctypes.c_double), ("h", ctypes.c_double), ("decimate", ctypes.c_int64),
                ("bus", _P * 3), ("nbus", ctypes.c_int64 * 3), ("rec", _P * 3),
                ("stride", ctypes.c_int64 * 3), ("n_stops", ctypes.c_int64),
                ("stop_pos", _P), ("stop_lim", _P), ("stop_code", _P), ("progress", _P)]


def _cache_dirs() -> list[Path]:
    env = os.environ.get("COSIM_CACHE")
    if env:
        return [Path(env)]
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return [Path(base) / "it2afstc-fmu", Path(tempfile.gettempdir()) / "it2afstc-fmu-cache"]


@functools.lru_cache(maxsize=1)
def c_loop_library() -> Any:
    """The compiled ``c/loop.c`` (a ``ctypes.CDLL``), built at first use; None when no C
    compiler works here."""
    cc = os.environ.get("CC") or shutil.which("gcc") or shutil.which("cc")
    if cc is None or os.name != "posix":
        return None
    flags = ["-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-ffp-contract=off",
             "-fPIC", "-shared"]
    key = hashlib.sha256(LOOP_SOURCE.read_bytes() + "\0".join([cc, *flags]).encode())
    name = f"cosim_loop_{key.hexdigest()[:16]}.so"
    for folder in _cache_dirs():
        lib = folder / name
        if not lib.is_file():
            try:
                folder.mkdir(parents=True, exist_ok=True)
                tmp = folder / f".{name}.{os.getpid()}.tmp"
                proc = subprocess.run([cc, *flags, str(LOOP_SOURCE), "-o", str(tmp)],
                                      capture_output=True, text=True, timeout=120)
                if proc.returncode != 0:
                    tmp.unlink(missing_ok=True)
                    return None
                os.replace(tmp, lib)
            except (OSError, subprocess.SubprocessError):
                continue
        if lib.stat().st_uid != os.getuid():
            continue  # a library someone else left in a shared folder is never loaded
        try:
            dll = ctypes.CDLL(str(lib))
        except OSError:
            continue
        dll.cosim_loop.restype = ctypes.c_int
        dll.cosim_loop.argtypes = [ctypes.POINTER(Op), ctypes.c_int64, ctypes.POINTER(Spec),
                                   ctypes.c_int64, ctypes.c_int64,
                                   ctypes.POINTER(ctypes.c_int64), ctypes.POINTER(ctypes.c_int64)]
        return dll
    return None


def c_loop_applies(plan: Plan) -> bool:
    """Whether the C loop can run this bound plan (module docstring)."""
    if os.environ.get("COSIM_LOOP", "").lower() == "python":
        return False
    for u in plan.units:
        if (Path(u.unzipdir) / "resources" / "slavemodule.txt").exists():
            return False  # pythonfmu: each call runs Python
    for sets in plan.sets:
        for _fn, _c, _vr, _n, _buf, gather, _fmi3, t in sets:
            if gather is not None and gather[2] is not None and t != "Real":
                return False
    return True


def _addr(x: Any) -> int:
    if isinstance(x, np.ndarray):
        return x.ctypes.data
    return ctypes.addressof(x)


def _fn(f: Any) -> int:
    return ctypes.cast(f, ctypes.c_void_p).value


def _ptr(x: Any) -> int | None:
    """An instance pointer (fmpy keeps it as an int or a ``c_void_p``) as an int."""
    return x if x is None or isinstance(x, int) else ctypes.cast(x, ctypes.c_void_p).value


def _ops(plan: Plan, keep: list[Any]) -> list[Op]:
    """The operations of one period in the Python loop's order (loopgen.compile_loop)."""
    m = plan.m
    per_unit = []
    for i, u in enumerate(plan.units):
        mult = m.multiples[u.name]
        inst = _ptr(u.component)
        sets, gets = [], []
        for fn, _c, vr, n, buf, gather, fmi3, t in plan.sets[i]:
            op = Op(kind=_OP_SET, unit=i, fmi=u.fmi, code=(i * 10 + _SET_CODE[t]) * 10,
                    mult=mult, n=n, fn=_fn(fn), inst=inst, vr=_addr(vr), buf=_addr(buf),
                    buf_type=_VAL[t])
            if gather is not None:
                idx, gnp, fac, off = gather
                idx64 = np.ascontiguousarray(idx, dtype=np.int64)
                keep.append(idx64)
                op.idx, op.src = idx64.ctypes.data, _addr(plan.bus[t])
                op.buf_type = 2 if gnp.dtype == np.bool_ else _VAL[t]
                if fac is not None:
                    fac, off = np.ascontiguousarray(fac, float), np.ascontiguousarray(off, float)
                    keep += [fac, off]
                    op.fac, op.off = fac.ctypes.data, off.ctypes.data
            sets.append(op)
        step = Op(kind=_OP_STEP, unit=i, fmi=u.fmi, code=(i * 10 + 1) * 10, mult=mult,
                  fn=_fn(u.fn[u.function_name("DoStep")]), inst=inst, hs=mult * plan.h)
        if u.fmi == 3:
            flags = u.step_flags
            step.event, step.terminate, step.early_return, step.last_time = (
                _addr(flags[0]), _addr(flags[1]), _addr(flags[2]), _addr(flags[3]))
        for fn, _c, vr, n, buf, t, _fmi3, copy in plan.gets[i]:
            op = Op(kind=_OP_GET, unit=i, fmi=u.fmi, code=(i * 10 + _GET_CODE[t]) * 10,
                    mult=mult, n=n, fn=_fn(fn), inst=inst, vr=_addr(vr), buf=_addr(buf),
                    buf_type=_VAL[t])
            if copy is not None:
                op.buf_type = 2
                op.copy_to = copy[0].ctypes.data
            gets.append(op)
        if plan.nan[i] is not None:
            view, _zeros = plan.nan[i]
            gets.append(Op(kind=_OP_NAN, unit=i, code=(i * 10 + 3) * 10, mult=mult,
                           n=view.size, values=view.ctypes.data))
        per_unit.append((sets, [step], gets))
    if m.algorithm == "jacobi":
        return [op for part in range(3) for ops in per_unit for op in ops[part]]
    return [op for ops in per_unit for part in ops for op in part]


def _rows(rec: np.ndarray) -> tuple[int, int] | None:
    """(address, row stride in elements) of a record array, or None (rows not contiguous)."""
    if rec.ndim != 2 or rec.shape[1] == 0:
        return (0, 0) if rec.ndim == 2 else None
    item = rec.itemsize
    if rec.strides[1] != item or rec.strides[0] % item or rec.strides[0] < rec.shape[1] * item:
        return None
    return rec.ctypes.data, rec.strides[0] // item


def compile_c_loop(plan: Plan, t0: float, h: float, decimate: int, rec_r: np.ndarray,
                   rec_i: np.ndarray, rec_b: np.ndarray,
                   stops: Sequence[tuple[int, float]] = (), progress: Any = None,
                   stop_code: int = 1_000_000):
    """The C loop for a bound plan (module docstring), or None where it does not apply.

    Arguments as :func:`cosim.engine.loopgen.compile_loop`; ``stop_code`` is its
    :data:`~cosim.engine.loopgen.STOP_CODE`.
    """
    if not c_loop_applies(plan):
        return None
    recs = [_rows(r) for r in (rec_r, rec_i, rec_b)]
    if any(r is None for r in recs):
        return None
    lib = c_loop_library()
    if lib is None:
        return None
    plan.h = h
    keep: list[Any] = []
    ops = _ops(plan, keep)
    arr = (Op * max(len(ops), 1))(*ops)
    finite = [(j, int(pos), float(lim)) for j, (pos, lim) in enumerate(stops)
              if not np.isinf(lim)]  # |x| > inf never holds
    stop_pos = np.array([p for _, p, _ in finite], dtype=np.int64)
    stop_lim = np.array([x for _, _, x in finite], dtype=float)
    stop_codes = np.array([stop_code + j for j, _, _ in finite], dtype=np.int64)
    spec = Spec(t0=t0, h=h, decimate=decimate, n_stops=len(finite),
                stop_pos=stop_pos.ctypes.data, stop_lim=stop_lim.ctypes.data,
                stop_code=stop_codes.ctypes.data,
                progress=_addr(progress) if progress is not None else None)
    for x, t in enumerate(("Real", "Integer", "Boolean")):
        spec.bus[x] = _addr(plan.bus[t])
        spec.nbus[x] = plan.nbus[t]
        spec.rec[x], spec.stride[x] = recs[x]
    keep += [arr, spec, stop_pos, stop_lim, stop_codes, rec_r, rec_i, rec_b, plan]
    k_out, row_io = ctypes.c_int64(), ctypes.c_int64()
    run, p_spec = lib.cosim_loop, ctypes.byref(spec)
    p_k, p_row, n_ops = ctypes.byref(k_out), ctypes.byref(row_io), len(ops)

    def loop(k0: int, k1: int, row: int) -> tuple[int, int, int]:
        row_io.value = row
        code = run(arr, n_ops, p_spec, k0, k1, p_k, p_row)
        return code, k_out.value, row_io.value

    loop.keep = keep  # the buffers the C side points into live as long as the loop
    return loop

"""Simulation results: structured arrays like fmpy's, written as CSV and ``.npz``.

A result is a numpy structured array with a ``time`` field and one field per variable
(``"Component.variable"``), float64 for Real, int32 for Integer, bool for Boolean.

* :func:`write_csv` writes fmpy's CSV layout (quoted names in the header, one row per time)
  with exact round-trip float formatting (:func:`format_csv_rows`: 17 significant digits,
  vectorised); Booleans as 0/1 so ``fmpy.util.read_csv`` reads the file back.
* :func:`write_npz` stores the array and a JSON metadata string.
* :func:`read_result` reads either back.
* :func:`sample_aligned` shifts the outputs of sampled-data components (the controller) one
  row back, so row k holds x(t_k), x_d(t_k) and u_k as the in-process runner records them
  (the master records FMI-style: u_k, computed in the step from t_k, appears at t_k+1).
* :func:`write_run` writes a :class:`cosim.master.RunResult` (CSV, npz, JSON summary).
  Every file is written under a temporary name and renamed when complete, so a killed run
  never leaves a short file that looks whole; a run that did not reach its stop time is
  marked partial in all three (``# partial: ...`` first line of the CSV, which fmpy's
  ``read_csv`` and :func:`read_csv` skip as a comment; ``"partial": true`` in the JSON and
  the npz metadata). :func:`prepare_output` checks an output folder before a run and removes
  the files a previous run left under the same stem, so a folder never mixes two runs.
"""

from __future__ import annotations

import functools
import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "format_csv_rows",
    "format_floats",
    "write_csv",
    "write_npz",
    "read_result",
    "read_csv",
    "sample_aligned",
    "write_run",
    "component_fields",
    "prepare_output",
    "RESULT_SUFFIXES",
]

#: The files :func:`write_run` writes per stem.
RESULT_SUFFIXES = (".csv", ".npz", ".json")


def _atomic(path: Path) -> Path:
    """The temporary name ``path`` is written under before its rename."""
    return path.with_name(f".{path.name}.{os.getpid()}.tmp")


def prepare_output(out_dir: str | os.PathLike, stem: str = "result") -> Path:
    """Check an output folder before a run and clear a previous run's files.

    Raises
    ------
    ValueError
        ``out_dir`` exists and is not a folder, or ``stem`` is not a plain file name, or a
        previous result file cannot be removed.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: exists and is not a folder")
    if not stem or "/" in stem or "\\" in stem or stem in (".", "..") or "\0" in stem:
        raise ValueError(f"--name {stem!r}: must be a plain file name")
    out.mkdir(parents=True, exist_ok=True)
    for suffix in RESULT_SUFFIXES:
        old = out / f"{stem}{suffix}"
        if old.is_symlink() or old.is_file():
            try:
                old.unlink()
            except OSError as e:
                raise ValueError(f"cannot remove the previous run's {old}: {e}") from None
        elif old.exists():
            raise ValueError(f"{old} exists and is not a file")
    return out


# ----------------------------------------------------------------------------- formatting
# Python's repr costs about 0.5 us per float and numpy.savetxt more: a 20 s run at 1 ms with
# 18 columns took longer to write than to co-simulate. The formatter below renders whole
# columns with numpy: D, the 17 significant digits of each finite double x, is the rounded
# product x 10^k in long double (x86-64: 64-bit significand; 10^k correctly rounded from its
# decimal text), which is within 0.52 units of the 17th digit of x; one unit is at most 0.9
# ulp(x) (x / ulp < 2^53, x / unit >= 1e16), so D 10^-k is within half an ulp of x and parses
# back to x exactly. Where long double is no wider than a double, every value is parsed back
# and compared instead, and a value that does not come back bit for bit takes Python's
# correctly rounded ``{:.16e}``. Either way every float round-trips exactly.

_FIELD = 24  # sign, d, '.', 16 digits, 'e', sign, 3 exponent digits
_CHUNK = 1 << 15  # rows formatted at once (bounds the memory of a long result)
_POW10_MAX = 400  # |k| <= 16 + 324 for any double
_WIDE = np.finfo(np.longdouble).nmant >= 63


@functools.cache
def _pow10() -> np.ndarray:
    return np.array([np.longdouble(f"1e{k}") for k in range(_POW10_MAX + 1)])


def _digits17(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """17 significant digits (int64 in [1e16, 1e17)) and decimal exponents of ``a`` > 0."""
    table = _pow10()
    with np.errstate(all="ignore"):
        e10 = np.floor(np.log10(a)).astype(np.int64)
    digits = np.zeros(a.shape, np.int64)
    todo = np.arange(a.size)
    for _ in range(3):  # log10 may be one off near a power of ten
        k = 16 - e10[todo]
        al = a[todo].astype(np.longdouble)
        p = table[np.abs(k)]
        m = np.rint(np.where(k >= 0, al * p, al / p))
        low, high = m < 1e16, m >= 1e17
        ok = ~(low | high)
        digits[todo[ok]] = m[ok].astype(np.int64)
        e10[todo[low]] -= 1
        e10[todo[high]] += 1
        todo = todo[~ok]
        if not todo.size:
            break
    for i in todo:  # Python for whatever did not settle
        digits[i], e10[i] = _py_digits(float(a[i]))
    return digits, e10


def _py_digits(v: float) -> tuple[int, int]:
    mant, exp = f"{v:.16e}".split("e")
    return int(mant.replace(".", "").lstrip("-")), int(exp)


def _render(neg: np.ndarray, digits: np.ndarray, e10: np.ndarray, strip: bool) -> np.ndarray:
    """The (n, 24) byte matrix of ``[-]d.dddddddddddddddde[+-]ddd``; with ``strip`` the
    positive sign, trailing zeros of the fraction (one kept) and a leading exponent zero are
    NUL (removed when the table is written)."""
    n = digits.size
    out = np.zeros((n, _FIELD), np.uint8)
    out[:, 0] = np.where(neg, ord("-"), 0 if strip else ord("+"))
    d = digits.copy()
    dig = np.empty((n, 17), np.uint8)
    for i in range(16, -1, -1):
        dig[:, i] = d % 10
        d //= 10
    out[:, 1] = dig[:, 0] + ord("0")
    out[:, 2] = ord(".")
    frac = dig[:, 1:] + ord("0")
    if strip:
        nz = dig[:, 1:] != 0
        keep = np.flip(np.logical_or.accumulate(np.flip(nz, axis=1), axis=1), axis=1)
        keep[:, 0] = True
        frac = np.where(keep, frac, 0)
    out[:, 3:19] = frac
    out[:, 19] = ord("e")
    out[:, 20] = np.where(e10 < 0, ord("-"), ord("+"))
    ea = np.abs(e10)
    out[:, 21] = ea // 100 + ord("0")
    if strip:
        out[:, 21] = np.where(ea < 100, 0, out[:, 21])
    out[:, 22] = ea // 10 % 10 + ord("0")
    out[:, 23] = ea % 10 + ord("0")
    return out


def _special(v: float) -> bytes:
    if v != v:
        return b"nan"
    if v == 0.0:
        return b"-0.0" if math.copysign(1.0, v) < 0 else b"0.0"
    return b"inf" if v > 0 else b"-inf"


def format_floats(x: np.ndarray) -> np.ndarray:
    """Every double of ``x`` as text that parses back to the same bits, vectorised.

    Returns an ``(len(x), 24)`` uint8 matrix, one value per row, padded with NUL bytes:
    17 significant digits in C's ``%e`` layout without trailing zeros (``1.0e-03``,
    ``-2.5000000000000001e+00``), ``0.0``, ``-0.0``, ``nan``, ``inf``, ``-inf``.
    """
    x = np.ascontiguousarray(x, dtype=np.float64).ravel()
    out = np.zeros((x.size, _FIELD), np.uint8)
    regular = np.isfinite(x) & (x != 0)
    idx = np.flatnonzero(regular)
    if idx.size:
        v = x[idx]
        neg = np.signbit(v)
        digits, e10 = _digits17(np.abs(v))
        if not _WIDE:  # no error bound: parse every value back
            full = _render(neg, digits, e10, strip=False)
            back = full.view(f"S{_FIELD}").ravel().astype(np.float64)
            for i in np.flatnonzero(back.view(np.int64) != v.view(np.int64)):
                digits[i], e10[i] = _py_digits(float(v[i]))
        out[idx] = _render(neg, digits, e10, strip=True)
    for i in np.flatnonzero(~regular):
        text = _special(float(x[i]))
        out[i, :len(text)] = np.frombuffer(text, np.uint8)
    return out


def _format_ints(x: np.ndarray) -> np.ndarray:
    text = np.array([str(v).encode() for v in x.tolist()] or [b""])
    return text.view(np.uint8).reshape(text.size, -1)[: x.size]


def format_csv_rows(columns: Sequence[np.ndarray]) -> bytes:
    """The CSV body (``,`` between fields, ``\n`` after each row) of equally long columns:
    floats exactly (:func:`format_floats`), integers and Booleans (as 0/1) as integers."""
    if not columns:
        return b""
    n = len(columns[0])
    chunks = []
    comma = np.full((min(n, _CHUNK), 1), ord(","), np.uint8)
    newline = np.full((min(n, _CHUNK), 1), ord("\n"), np.uint8)
    for start in range(0, n, _CHUNK):
        stop = min(n, start + _CHUNK)
        parts = []
        for j, col in enumerate(columns):
            c = np.asarray(col)[start:stop]
            if c.dtype == np.bool_ or np.issubdtype(c.dtype, np.integer):
                parts.append(_format_ints(c.astype(np.int64)))
            else:
                parts.append(format_floats(c))
            parts.append((comma if j + 1 < len(columns) else newline)[: stop - start])
        chunks.append(np.hstack(parts).tobytes().replace(b"\0", b""))
    return b"".join(chunks)


def write_csv(path: str | os.PathLike, data: np.ndarray,
              columns: Sequence[str] | None = None, partial: str | None = None) -> Path:
    """Write a structured result as CSV in fmpy's layout.

    Parameters
    ----------
    path : path-like
        Output file.
    data : numpy.ndarray
        Structured array with a ``time`` field.
    columns : sequence of str, optional
        Fields to write after ``time`` (default: all).
    partial : str, optional
        Why the result is incomplete: written as a ``# partial: ...`` first line.

    Returns
    -------
    Path
    """
    names = list(data.dtype.names)
    if columns is not None:
        missing = [c for c in columns if c not in names]
        if missing:
            raise KeyError(f"no such variable(s) in the result: {', '.join(missing)}")
        names = ["time"] + [c for c in columns if c != "time"]
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    header = ",".join(f'"{n}"' for n in names)
    tmp = _atomic(p)
    try:
        with open(tmp, "wb") as f:
            if partial:
                f.write(("# partial: " + " ".join(partial.split()) + "\n").encode())
            f.write((header + "\n").encode())
            if len(data):
                f.write(format_csv_rows([data[n] for n in names]))
        os.replace(tmp, p)
    finally:
        if tmp.exists():
            tmp.unlink()
    return p


def write_npz(path: str | os.PathLike, data: np.ndarray,
              meta: Mapping[str, Any] | None = None) -> Path:
    """Write a structured result (``data``) and JSON metadata (``meta``) to ``.npz``."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = _atomic(p).with_suffix(".npz")
    try:
        np.savez_compressed(tmp, data=data,
                            meta=np.array(json.dumps(dict(meta or {}), default=str)))
        os.replace(tmp, p)
    finally:
        if tmp.exists():
            tmp.unlink()
    return p


def read_csv(path: str | os.PathLike) -> np.ndarray:
    """Read a CSV written by :func:`write_csv` (or fmpy) into a structured float array."""
    p = Path(path)
    skip = 0
    with open(p) as f:
        header = f.readline()
        while header.startswith("#"):  # "# partial: ..." of an incomplete run
            skip += 1
            header = f.readline()
    names = [n.strip().strip('"') for n in header.strip().split(",")]
    raw = np.loadtxt(p, delimiter=",", skiprows=skip + 1, ndmin=2)
    out = np.empty(raw.shape[0], dtype=[(n, np.float64) for n in names])
    for j, n in enumerate(names):
        out[n] = raw[:, j]
    return out


def read_result(path: str | os.PathLike) -> np.ndarray:
    """Read a result written by :func:`write_csv` or :func:`write_npz`."""
    p = Path(path)
    if p.suffix.lower() == ".npz":
        with np.load(p, allow_pickle=False) as z:
            return z["data"]
    return read_csv(p)


def component_fields(data: np.ndarray, component: str) -> list[str]:
    """Fields of ``data`` that belong to ``component`` (``"Component.*"``)."""
    return [n for n in data.dtype.names if n.startswith(component + ".")]


def sample_aligned(data: np.ndarray, components: Iterable[str] = ("Controller",)) -> np.ndarray:
    """Shift sampled-data components' outputs one row back (row k: x(t_k), x_d(t_k), u_k).

    The master records FMI-style: after ``doStep(t_k, h)`` the controller's output is u_k and
    is stored with time t_k+1.  The returned array has one row fewer; the fields of
    ``components`` in row k hold the values recorded at row k+1.
    """
    if len(data) < 2:
        return data[:0].copy()
    out = data[:-1].copy()
    for comp in components:
        for n in component_fields(data, comp):
            out[n] = data[n][1:]
    return out


def write_run(result: Any, out_dir: str | os.PathLike, stem: str = "result",
              columns: Sequence[str] | None = None, extra: Mapping[str, Any] | None = None
              ) -> dict[str, Path]:
    """Write a :class:`cosim.master.RunResult`: ``<stem>.csv``, ``<stem>.npz`` and
    ``<stem>.json`` (status, error, wall time, steps, order, algorithm, ``extra``).

    Written also for a failed run (the rows recorded before the failure)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    meta = {
        "status": result.status,
        "error": result.error,
        "wall_s": result.wall_s,
        "init_s": result.init_s,
        "steps": result.steps,
        "step_size": result.step_size,
        "algorithm": result.algorithm,
        "order": list(result.order),
        "failure": result.failure,
    }
    meta.update(dict(extra or {}))
    partial = None
    if result.status != "ok":
        first = (result.error or result.status).splitlines()[0]
        partial = f"status {result.status}, {len(result.data)} rows: {first}"
    meta["partial"] = partial is not None
    meta["rows"] = len(result.data)
    paths = {
        "csv": write_csv(out / f"{stem}.csv", result.data, columns, partial),
        "npz": write_npz(out / f"{stem}.npz", result.data, meta),
    }
    jp = out / f"{stem}.json"
    tmp = _atomic(jp)
    tmp.write_text(json.dumps(meta, indent=2, default=str) + "\n")
    os.replace(tmp, jp)  # the summary last: a result.json means the other two are whole
    paths["json"] = jp
    return paths

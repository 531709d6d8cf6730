"""Simulation results: structured arrays like fmpy's, written as CSV and ``.npz``.

A result is a numpy structured array with a ``time`` field and one field per variable
(``"Component.variable"``), float64 for Real, int32 for Integer, bool for Boolean.

* :func:`write_csv` writes fmpy's CSV layout (quoted names in the header, one row per time)
  with round-trip float formatting (``%.17g``); Booleans as 0/1 so ``fmpy.util.read_csv``
  reads the file back.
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

import json
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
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
    fmts = []
    cols = []
    for n in names:
        col = data[n]
        if col.dtype == np.bool_:
            col = col.astype(np.int32)
        if np.issubdtype(col.dtype, np.integer):
            fmts.append("%d")
        else:
            fmts.append("%.17g")
        cols.append(col)
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    header = ",".join(f'"{n}"' for n in names)
    tmp = _atomic(p)
    try:
        with open(tmp, "w", newline="\n") as f:
            if partial:
                f.write("# partial: " + " ".join(partial.split()) + "\n")
            f.write(header + "\n")
            if len(data):
                table = np.empty((len(data), len(names)), dtype=object)
                for j, col in enumerate(cols):
                    table[:, j] = col
                np.savetxt(f, table, fmt=fmts, delimiter=",")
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

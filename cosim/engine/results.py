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
]


def write_csv(path: str | os.PathLike, data: np.ndarray,
              columns: Sequence[str] | None = None) -> Path:
    """Write a structured result as CSV in fmpy's layout.

    Parameters
    ----------
    path : path-like
        Output file.
    data : numpy.ndarray
        Structured array with a ``time`` field.
    columns : sequence of str, optional
        Fields to write after ``time`` (default: all).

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
    with open(p, "w", newline="\n") as f:
        f.write(header + "\n")
        if len(data):
            table = np.empty((len(data), len(names)), dtype=object)
            for j, col in enumerate(cols):
                table[:, j] = col
            np.savetxt(f, table, fmt=fmts, delimiter=",")
    return p


def write_npz(path: str | os.PathLike, data: np.ndarray,
              meta: Mapping[str, Any] | None = None) -> Path:
    """Write a structured result (``data``) and JSON metadata (``meta``) to ``.npz``."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(p, data=data, meta=np.array(json.dumps(dict(meta or {}), default=str)))
    return p


def read_csv(path: str | os.PathLike) -> np.ndarray:
    """Read a CSV written by :func:`write_csv` (or fmpy) into a structured float array."""
    p = Path(path)
    with open(p) as f:
        header = f.readline().strip()
    names = [n.strip().strip('"') for n in header.split(",")]
    raw = np.loadtxt(p, delimiter=",", skiprows=1, ndmin=2)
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
    paths = {
        "csv": write_csv(out / f"{stem}.csv", result.data, columns),
        "npz": write_npz(out / f"{stem}.npz", result.data, meta),
    }
    jp = out / f"{stem}.json"
    jp.write_text(json.dumps(meta, indent=2, default=str) + "\n")
    paths["json"] = jp
    return paths

"""The campaign's result table: columns, flattening a run's row, CSV and binary IO.

``results.csv`` is appended as runs finish and rewritten sorted by run id at the end;
``results.npz`` (or ``results.parquet`` with pyarrow) holds the same table. :func:`read_table`
reads the CSV back with typed cells.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..study.metrics import METRIC_KEYS
from .spec import CampaignError, CampaignSpec, RunSpec

__all__ = ["COMBINED", "flatten_row", "format_cell", "has_controller", "read_table",
           "table_columns", "write_binary_table", "write_csv"]

#: Per-run metrics combined over the joints: RMS over joints (and time) or max over joints.
COMBINED = {"rms_e": "rms", "rms_e_ss": "rms", "max_e_ss": "max", "chattering_ss": "rms"}


def has_controller(spec: CampaignSpec) -> bool:
    """Whether the table names a controller per row: the paper loop, a controller axis, or
    an SSP system with a controller component (named by its FMU's modelName)."""
    return spec.paper_loop or spec.controller is not None or "controller" in spec.grid or \
        "ssp" in spec.channels.get("models", {})


def table_columns(spec: CampaignSpec, n_joints: int) -> list[str]:
    """The table's columns: run id, the varied inputs, status, metrics per joint and combined."""
    cols = ["run_id", "controller"] if has_controller(spec) else ["run_id", "system"]
    cols += [v for v in spec.varied if v != "controller"]
    cols += ["status", "t_end", "steps"]
    for k in METRIC_KEYS:
        if k in COMBINED:
            cols.append(k)
        cols += [f"{k}[{i}]" for i in range(1, n_joints + 1)]
    cols += ["error", "sim_s", "wall_s", "worker"]
    return cols


def format_cell(v: Any) -> str:
    """One CSV cell (round-trip floats, ``nan``/``inf``, booleans as ``true``/``false``)."""
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    return str(v)


def flatten_row(run: RunSpec, row: Mapping[str, Any], spec: CampaignSpec) -> dict[str, Any]:
    """One table row from a run and the worker's row of scalars (metrics flattened per joint)."""
    out: dict[str, Any] = {"run_id": run.run_id}
    if not has_controller(spec):
        out["system"] = spec.ssp.stem if spec.ssp is not None else "system"
    elif run.system_key == "ssp":  # the SSP's own controller: named by its modelName
        out["controller"] = spec.channels.get("models", {}).get("ssp") or "ssp"
    else:
        out["controller"] = run.system_key
    for k, v in run.inputs.items():
        if k != "controller":
            out[k] = v
    out["status"] = row["status"]
    out["t_end"] = row.get("t_end", math.nan)
    out["steps"] = row.get("steps", 0)
    m = row.get("metrics")
    nj = len(spec.error_vars)
    for k in METRIC_KEYS:
        vals = list(m[k]) if m else [math.nan] * nj
        if k in COMBINED:
            a = np.asarray(vals, dtype=float)
            out[k] = float(np.sqrt(np.mean(a ** 2)) if COMBINED[k] == "rms" else np.max(a))
        for i, v in enumerate(vals, 1):
            out[f"{k}[{i}]"] = float(v)
    out["error"] = row.get("error", "") or ""
    out["sim_s"] = row.get("sim_s", math.nan)
    out["wall_s"] = row.get("wall_s", math.nan)
    out["worker"] = row.get("worker", "")
    return out


def _parse_cell(s: str) -> Any:
    if s == "":
        return ""
    if s in ("true", "false"):
        return s == "true"
    try:
        return int(s)
    except ValueError:
        pass
    try:
        return float(s)
    except ValueError:
        return s


def _decode_table(p: Path, data: bytes) -> str:
    """The table's text; NUL bytes or invalid UTF-8 raise naming the file and the line."""
    nul = data.find(b"\0")
    if nul >= 0:
        line = data.count(b"\n", 0, nul) + 1
        raise CampaignError(f"{p}: line {line} holds a NUL byte: "
                            "the table is damaged (fix or remove it, or use another --out)")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        raise CampaignError(f"{p}: line {line} is not valid UTF-8 (byte {e.start}): the "
                            "table is damaged (fix or remove it, or use another --out)") from None


def read_table(path: str | os.PathLike) -> list[dict[str, Any]]:
    """Rows of a campaign ``results.csv`` (values typed: int, float, bool, str); a trailing
    partial line (an interrupted write) is dropped."""
    p = Path(path)
    text = _decode_table(p, p.read_bytes())
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    rows = []
    reader = csv.DictReader(io.StringIO(text))
    for r in reader:
        if None in r or any(v is None for v in r.values()):
            continue
        rows.append({k: _parse_cell(v) for k, v in r.items()})
    return rows


def write_csv(path: Path, cols: list[str], rows: Iterable[Mapping[str, Any]]) -> None:
    """Write ``path`` atomically (through a ``.tmp`` file) with the header ``cols``."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(cols)
        for r in rows:
            w.writerow([format_cell(r.get(c)) for c in cols])
    os.replace(tmp, path)


def write_binary_table(out: Path, cols: list[str], rows: list[dict[str, Any]],
                        meta: Mapping[str, Any]) -> Path:
    """Write the table as ``results.parquet`` (with pyarrow) or ``results.npz``; its path."""
    arrays = {}
    for c in cols:
        vals = [r.get(c) for r in rows]
        if all(isinstance(v, bool) for v in vals) and vals:
            arrays[c] = np.array(vals, dtype=bool)
        elif all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in vals) \
                and vals:
            arrays[c] = np.array(vals, dtype=np.int64)
        elif all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
            arrays[c] = np.array(vals, dtype=np.float64)
        else:
            arrays[c] = np.array(["" if v is None else str(v) for v in vals], dtype=str)
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        dtype = [(c, a.dtype) for c, a in arrays.items()]
        table = np.empty(len(rows), dtype=dtype)
        for c, a in arrays.items():
            table[c] = a
        path = out / "results.npz"
        np.savez(path, table=table, columns=np.array(cols),
                 meta=np.array(json.dumps(dict(meta), default=str)))
        return path
    path = out / "results.parquet"  # pragma: no cover - pyarrow is not installed by default
    tbl = pa.table({c: arrays[c] for c in cols})
    tbl = tbl.replace_schema_metadata({"cosim": json.dumps(dict(meta), default=str)})
    pq.write_table(tbl, path)
    return path

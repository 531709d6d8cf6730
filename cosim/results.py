"""Compatibility shim: this module moved to :mod:`cosim.engine.results` (import from there).

Kept so that scripts written against the flat layout keep working; it re-exports the
public names only.
"""

from __future__ import annotations

from .engine.results import (
    component_fields,
    read_csv,
    read_result,
    sample_aligned,
    write_csv,
    write_npz,
    write_run,
)

__all__ = [
    "component_fields",
    "read_csv",
    "read_result",
    "sample_aligned",
    "write_csv",
    "write_npz",
    "write_run",
]

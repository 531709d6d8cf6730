"""Compatibility shim: this module moved to :mod:`cosim.engine.master` (import from there).

Kept so that scripts written against the flat layout keep working; it re-exports the
public names only.
"""

from __future__ import annotations

from .engine.master import (
    STATUS_NAMES,
    Master,
    MasterError,
    RunResult,
    extract_fmu,
    load_model_description,
)

__all__ = [
    "STATUS_NAMES",
    "Master",
    "MasterError",
    "RunResult",
    "extract_fmu",
    "load_model_description",
]

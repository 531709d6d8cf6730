"""Public API: ``cosim.master`` is the stable import path of what it re-exports from
:mod:`cosim.engine.master` (README, "Public API").

The rooms (``cosim.engine``, ``cosim.study``) may split or move modules; the names listed in
``__all__`` stay importable from here with the same objects (``tests/test_layout.py``).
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

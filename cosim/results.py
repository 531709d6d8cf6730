"""Public API: ``cosim.results`` is the stable import path of what it re-exports from
:mod:`cosim.engine.results` (README, "Public API").

The rooms (``cosim.engine``, ``cosim.study``) may split or move modules; the names listed in
``__all__`` stay importable from here with the same objects (``tests/test_layout.py``).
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

"""Public API: ``cosim.metrics`` is the stable import path of what it re-exports from
:mod:`cosim.study.metrics` (README, "Public API").

The rooms (``cosim.engine``, ``cosim.study``) may split or move modules; the names listed in
``__all__`` stay importable from here with the same objects (``tests/test_layout.py``).
"""

from __future__ import annotations

from .study.metrics import (
    METRIC_KEYS,
    chattering_index,
    compute_metrics,
    highpass,
)

__all__ = [
    "METRIC_KEYS",
    "chattering_index",
    "compute_metrics",
    "highpass",
]

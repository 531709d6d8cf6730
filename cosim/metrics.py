"""Compatibility shim: this module moved to :mod:`cosim.study.metrics` (import from there).

Kept so that scripts written against the flat layout keep working; it re-exports the
public names only.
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

"""Compatibility shim: this module moved to :mod:`cosim.engine.ssp` (import from there).

Kept so that scripts written against the flat layout keep working; it re-exports the
public names only. The paper's loop (``write_paper_ssp``, ``paper_connections``) is
:mod:`cosim.study.paper_ssp`.
"""

from __future__ import annotations

from .engine.ssp import (
    NS,
    Connection,
    SSPError,
    System,
    read_system,
    validate_ssd_bytes,
    write_ssp,
)
from .study.paper_ssp import (
    paper_connections,
    write_paper_ssp,
)

__all__ = [
    "NS",
    "Connection",
    "SSPError",
    "System",
    "read_system",
    "validate_ssd_bytes",
    "write_ssp",
    "paper_connections",
    "write_paper_ssp",
]

"""Public API: ``cosim.ssp`` is the stable import path of what it re-exports from
:mod:`cosim.engine.ssp` (README, "Public API").

The rooms (``cosim.engine``, ``cosim.study``) may split or move modules; the names listed in
``__all__`` stay importable from here with the same objects (``tests/test_layout.py``).
The paper's loop (``write_paper_ssp``, ``paper_connections``) is :mod:`cosim.study.paper_ssp`.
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

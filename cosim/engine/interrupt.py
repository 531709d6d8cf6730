"""SIGTERM handled as Ctrl-C by the long-running commands (run, paper, sweep, tune): the
``KeyboardInterrupt`` path then shuts the children and clusters down and keeps the rows."""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator
from typing import Any

__all__ = ["sigterm_as_interrupt"]


def _raise_interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Within the block SIGTERM raises ``KeyboardInterrupt``; the previous handler comes back
    after it. Outside the main thread (where no handler can be set) SIGTERM is left alone."""
    try:
        previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)

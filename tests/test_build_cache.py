"""The shared test build is keyed by the sources and by the environment that builds them."""

from __future__ import annotations

import sys

import _build_cache


def test_key_changes_with_the_interpreter(monkeypatch):
    key = _build_cache.source_key()
    monkeypatch.setattr(sys, "executable", sys.executable + "-other")
    assert _build_cache.source_key() != key


def test_key_changes_with_the_numpy_version(monkeypatch):
    """CI's second run (the oldest accepted numpy) must not reuse the first run's FMUs: their
    build_info.json records the numpy that built them."""
    key = _build_cache.source_key()
    real = _build_cache.metadata.version
    monkeypatch.setattr(_build_cache.metadata, "version",
                        lambda d: "0.0.1" if d == "numpy" else real(d))
    assert _build_cache.source_key() != key

"""``python -m bench`` without the dev extra: a peer that is not installed (libcosimpy) is
skipped with a note, the rest of the master group still runs."""

from __future__ import annotations

import importlib.util

from _fmu_support import built_fmus

from bench import master_cases


def test_missing_libcosim_peer_is_skipped(monkeypatch, tmp_path, capsys):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "libcosimpy" else real(name, *a))
    assert master_cases.libcosim_installed() is False
    out = master_cases.bench_paper(t_end=0.05, work_dir=tmp_path, fmu_dir=built_fmus())
    assert out["status"] == "ok" and out["libcosim"] == "not installed"
    assert out["libcosim_wall_s"] is None
    assert "libcosimpy not installed" in capsys.readouterr().err

"""The ``cosim`` entry point: help, version, one-line errors, --debug."""

import subprocess
import sys

import pytest

from cosim.cli import main


def test_help_lists_every_subcommand(capsys):
    assert main([]) == 0
    out = capsys.readouterr().out
    for cmd in ("paper", "run", "validate", "plot", "sweep", "tune"):
        assert cmd in out


def test_version():
    proc = subprocess.run([sys.executable, "-m", "cosim", "--version"], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout.startswith("cosim ")


def test_errors_are_one_line_unless_debug(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "cosim", "paper", "--in-process", "--t-end",
                           "1", "--ss-start", "2", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2  # a bad option, checked before the first run
    assert proc.stderr.strip().count("\n") == 0 and "--ss-start" in proc.stderr
    assert "Traceback" not in proc.stderr
    with pytest.raises(ValueError, match="ss-start"):
        main(["--debug", "paper", "--in-process", "--t-end", "1", "--ss-start", "2", "--out",
              str(tmp_path)])

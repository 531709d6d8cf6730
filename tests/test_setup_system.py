"""The README's test command installs the system packages the suite needs
(``tests/setup_system.py``): what it reports and the exact command it prints."""

from __future__ import annotations

import setup_system


def test_every_package_the_suite_needs_is_installed_here(capsys):
    assert setup_system.missing_packages() == []
    assert setup_system.main(["--check"]) == 0
    assert "every package the suite needs is installed" in capsys.readouterr().out


def test_missing_packages_are_named_with_the_exact_apt_command(monkeypatch, capsys):
    monkeypatch.setattr(setup_system, "_installed", lambda p: p not in ("wine64", "qemu-user"))
    assert setup_system.missing_packages() == ["wine64", "qemu-user"]
    assert setup_system.main(["--check"]) == 1
    out = capsys.readouterr()
    assert "missing wine64 (run the win64 C host on the win64 binaries)" in out.out
    assert out.err.strip().endswith(
        "apt-get install -y -q --no-install-recommends wine64 qemu-user")

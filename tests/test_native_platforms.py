"""Native builds on any machine with a C compiler: the platforms whose compilers are present
by default (the host's always), one line per platform left out naming the package that adds
it, ``--platforms`` required whole, and the build cache keyed on the platforms."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from fmu_export import native_build as nb
from fmu_export.native_cache import native_outdated

ROOT = Path(__file__).resolve().parents[1]
ALL = ("linux64", "win64", "aarch64-linux")


def _hide(monkeypatch, *compilers: str) -> None:
    real = shutil.which
    monkeypatch.setattr(shutil, "which", lambda c, *a, **k: None if c in compilers
                        else real(c, *a, **k))


def test_the_table_knows_three_platforms_and_their_folders():
    assert tuple(nb.PLATFORMS) == ALL
    assert nb.host_platform() == "linux64"  # this machine (x86_64 Linux)
    assert nb.platform_compiler("linux64") == "gcc"
    assert nb.platform_compiler("win64") == "x86_64-w64-mingw32-gcc"
    assert [t[0] for t in nb.platform_targets(2, ALL)] == ["linux64", "win64"]
    assert [t[0] for t in nb.platform_targets(3, ALL)] == ["x86_64-linux", "x86_64-windows",
                                                          "aarch64-linux"]


def test_parse_platforms_accepts_fmi3_tuples_and_names_the_known():
    assert nb.parse_platforms("win64, linux64") == ("linux64", "win64")
    assert nb.parse_platforms("x86_64-linux,aarch64-linux") == ("linux64", "aarch64-linux")
    with pytest.raises(ValueError, match="unknown platform 'darwin64'; known: linux64, win64, "
                                         "aarch64-linux"):
        nb.parse_platforms("linux64,darwin64")
    with pytest.raises(ValueError, match="no platform given"):
        nb.parse_platforms(" , ")


def test_default_is_every_present_compiler_with_one_line_per_platform_left_out(monkeypatch):
    assert nb.select_platforms() == (ALL, [])  # everything is installed here
    _hide(monkeypatch, "x86_64-w64-mingw32-gcc", "aarch64-linux-gnu-gcc")
    plats, notes = nb.select_platforms()
    assert plats == ("linux64",)
    assert notes == [
        "native build: left out win64: compiler x86_64-w64-mingw32-gcc not found (Debian: "
        "apt-get install gcc-mingw-w64-x86-64)",
        "native build: left out aarch64-linux: compiler aarch64-linux-gnu-gcc not found "
        "(Debian: apt-get install gcc-aarch64-linux-gnu libc6-dev-arm64-cross)"]


def test_a_requested_set_is_required_whole(monkeypatch):
    _hide(monkeypatch, "x86_64-w64-mingw32-gcc")
    assert nb.select_platforms("linux64,aarch64-linux") == (("linux64", "aarch64-linux"), [])
    with pytest.raises(ValueError, match=r"cannot build win64: compiler x86_64-w64-mingw32-gcc "
                                         r"not found \(Debian: apt-get install "
                                         r"gcc-mingw-w64-x86-64\)"):
        nb.select_platforms("linux64,win64")


def test_the_host_compiler_is_always_required(monkeypatch):
    _hide(monkeypatch, "gcc")
    with pytest.raises(ValueError, match="cannot build the host's platform linux64: compiler "
                                         "gcc not found"):
        nb.select_platforms()


def test_fmi2_has_no_aarch64_folder():
    with pytest.raises(ValueError, match="FMI 2.0 defines no binaries folder for aarch64-linux"):
        nb.platform_targets(2, ("aarch64-linux",))


def _build(out: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "build_fmus.py"), "--native", "--only",
                           "Reference", "--out", str(out), *args], capture_output=True,
                          text=True, cwd=ROOT, timeout=900)


def test_build_fmus_refuses_a_bad_set_before_building(tmp_path):
    r = _build(tmp_path, "--platforms", "linux64,sparc")
    assert r.returncode == 2 and "unknown platform 'sparc'" in r.stderr, r.stderr
    r = _build(tmp_path, "--fmi", "2", "--platforms", "aarch64-linux")
    assert r.returncode == 2 and "FMI 2.0 defines no binaries folder" in r.stderr, r.stderr
    assert not (tmp_path / "native").exists()


def test_a_build_for_one_platform_carries_it_alone_and_the_cache_keys_on_it(tmp_path,
                                                                          monkeypatch):
    r = _build(tmp_path, "--fmi", "2,3", "--platforms", "linux64")
    assert r.returncode == 0, r.stderr
    assert r.stderr.strip() == ""  # a required set: nothing left out, nothing to say
    for sub, folder in (("native", "linux64"), ("native-fmi3", "x86_64-linux")):
        with zipfile.ZipFile(tmp_path / sub / "Reference.fmu") as zf:
            bins = sorted(n for n in zf.namelist() if n.startswith("binaries/"))
            md = zf.read("modelDescription.xml").decode()
        assert bins == [f"binaries/{folder}/Reference.so"]
        assert f'platforms="{folder}"' in md
    # the contract the cache compares against: the pythonfmu FMU of the same name
    b = subprocess.run([sys.executable, str(ROOT / "build_fmus.py"), "--only", "Reference",
                        "--out", str(tmp_path)], capture_output=True, text=True, cwd=ROOT,
                       timeout=900)
    assert b.returncode == 0, b.stderr
    for v in (2, 3):
        assert native_outdated(tmp_path, ["Reference"], v, platforms="linux64") == []
        assert native_outdated(tmp_path, ["Reference"], v) == ["Reference"]  # all present here
        assert native_outdated(tmp_path, ["Reference"], v, "linux64,win64") == ["Reference"]
    _hide(monkeypatch, "x86_64-w64-mingw32-gcc", "aarch64-linux-gnu-gcc")
    assert native_outdated(tmp_path, ["Reference"], 2) == []  # a machine with gcc alone


def test_main_native_prints_each_platform_left_out(tmp_path, monkeypatch, capsys):
    _hide(monkeypatch, "aarch64-linux-gnu-gcc")
    paths = nb.main_native(str(tmp_path), ["Reference"], "3", None, None)
    err = capsys.readouterr().err
    assert err.strip() == ("native build: left out aarch64-linux: compiler aarch64-linux-gnu-gcc "
                           "not found (Debian: apt-get install gcc-aarch64-linux-gnu "
                           "libc6-dev-arm64-cross)")
    with zipfile.ZipFile(paths[0]) as zf:
        bins = sorted(n for n in zf.namelist() if n.startswith("binaries/"))
    assert bins == ["binaries/x86_64-linux/Reference.so", "binaries/x86_64-windows/Reference.dll"]

"""Crafted archives and XML: path escapes, absolute paths, links, zip bombs, entities."""

from __future__ import annotations

import stat
import zipfile

import pytest
from fmus.build_test_fmus import build_all

from cosim.engine.master import Master, MasterError
from cosim.engine.safe_archive import (
    ArchiveError,
    ArchiveLimits,
    UnsafeXMLError,
    check_archive_xml,
    parse_xml,
    safe_extract,
)
from cosim.engine.ssp import SSPError, System, read_system, write_ssp


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    return build_all(tmp_path_factory.getbasetemp() / "master_test_fmus")


def make_zip(path, entries):
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for e in entries:
            if isinstance(e, zipfile.ZipInfo):
                zf.writestr(e, b"target")
            else:
                name, data = e
                zf.writestr(name, data)
    return path


@pytest.mark.parametrize("name", ["../evil.txt", "a/../../evil.txt", "/etc/evil",
                                  "C:/evil.txt", "a\\..\\evil.txt"])
def test_escaping_entries_are_rejected(tmp_path, name):
    z = make_zip(tmp_path / "x.fmu", [("modelDescription.xml", "<a/>"), (name, "x")])
    with pytest.raises(ArchiveError):
        safe_extract(z, tmp_path / "out")
    assert not (tmp_path / "evil.txt").exists()


def test_symlink_entry_is_rejected(tmp_path):
    info = zipfile.ZipInfo("link")
    info.external_attr = (stat.S_IFLNK | 0o777) << 16
    z = make_zip(tmp_path / "l.fmu", [info])
    with pytest.raises(ArchiveError, match="symbolic link"):
        safe_extract(z, tmp_path / "out")


def test_zip_bomb_limits(tmp_path):
    z = make_zip(tmp_path / "b.fmu", [("big.bin", b"\0" * (4 << 20))])
    with pytest.raises(ArchiveError, match="compression ratio|limit"):
        safe_extract(z, tmp_path / "o1")
    with pytest.raises(ArchiveError, match="total uncompressed size"):
        safe_extract(z, tmp_path / "o2", ArchiveLimits(max_total_size=1 << 20, max_ratio=1e9))
    many = make_zip(tmp_path / "m.fmu", [(f"f{i}", "x") for i in range(30)])
    with pytest.raises(ArchiveError, match="entries exceed"):
        safe_extract(many, tmp_path / "o3", ArchiveLimits(max_entries=10))


def test_forged_sizes_are_caught_while_extracting(tmp_path):
    z = make_zip(tmp_path / "f.fmu", [("a.txt", b"y" * 5000)])
    raw = bytearray(z.read_bytes())
    # shrink the declared uncompressed size in the central directory and local header
    with zipfile.ZipFile(z) as zf:
        info = zf.infolist()[0]
    size = info.file_size.to_bytes(4, "little")
    raw = raw.replace(size, (10).to_bytes(4, "little"))
    z.write_bytes(bytes(raw))
    with pytest.raises((ArchiveError, zipfile.BadZipFile)):
        safe_extract(z, tmp_path / "o")


XXE = b"""<?xml version="1.0"?>
<!DOCTYPE a [<!ENTITY x SYSTEM "file:///etc/passwd">]>
<a>&x;</a>"""
LAUGHS = b"""<?xml version="1.0"?>
<!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;&lol;">]>
<lolz>&lol2;</lolz>"""


@pytest.mark.parametrize("doc", [XXE, LAUGHS, XXE.decode().encode("utf-16")])
def test_entities_are_rejected(doc):
    with pytest.raises(UnsafeXMLError, match="DOCTYPE"):
        parse_xml(doc)


def test_malformed_xml():
    with pytest.raises(UnsafeXMLError, match="malformed"):
        parse_xml(b"<a><b></a>")


def test_fmu_with_entity_in_model_description(tmp_path):
    z = make_zip(tmp_path / "e.fmu", [("modelDescription.xml", XXE)])
    with pytest.raises(MasterError, match="DOCTYPE"):
        Master(System(name="e", components={"A": z}), step=0.1)


def test_fmu_with_escaping_entry_refused_by_master(tmp_path, fmus):
    src = fmus["Ramp"]
    bad = tmp_path / "bad.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(bad, "w") as zout:
        for i in zin.infolist():
            zout.writestr(i, zin.read(i))
        zout.writestr("../../outside.txt", "x")
    with pytest.raises(MasterError, match="escapes"):
        Master(System(name="e", components={"A": bad}), step=0.1)


def test_ssp_with_entity_or_escape(tmp_path, fmus):
    good = write_ssp(tmp_path / "g.ssp", System(name="g", components={"A": fmus["Ramp"]}))
    with zipfile.ZipFile(good) as zf:
        ssd = zf.read("SystemStructure.ssd")
    evil = ssd.replace(b"<ssd:SystemStructureDescription",
                       b'<!DOCTYPE x [<!ENTITY e SYSTEM "file:///etc/passwd">]>\n'
                       b"<ssd:SystemStructureDescription", 1)
    a = make_zip(tmp_path / "a.ssp", [("SystemStructure.ssd", evil)])
    with pytest.raises(SSPError, match="DOCTYPE"):
        read_system(a)
    with pytest.raises(UnsafeXMLError):
        check_archive_xml(a)
    b = make_zip(tmp_path / "b.ssp", [("SystemStructure.ssd", ssd), ("../x.fmu", "x")])
    with pytest.raises(SSPError, match="escapes"):
        read_system(b)
    # a component source pointing outside the archive
    out = ssd.replace(b"resources/A.fmu", b"../../A.fmu")
    c = make_zip(tmp_path / "c.ssp", [("SystemStructure.ssd", out)])
    with pytest.raises(SSPError, match="outside the SSP archive"):
        read_system(c)
    d = make_zip(tmp_path / "d.ssp", [("SystemStructure.ssd",
                                       ssd.replace(b"resources/A.fmu", b"http://x.org/A.fmu"))])
    with pytest.raises(SSPError, match="URI scheme"):
        read_system(d)


def test_ssd_folder_with_entity(tmp_path):
    (tmp_path / "SystemStructure.ssd").write_bytes(LAUGHS)
    with pytest.raises(SSPError, match="DOCTYPE"):
        read_system(tmp_path)


def test_invalid_ssd_fails_schema(tmp_path, fmus):
    good = write_ssp(tmp_path / "f", System(name="g", components={"A": fmus["Ramp"]}))
    ssd = (good / "SystemStructure.ssd").read_text()
    (good / "SystemStructure.ssd").write_text(ssd.replace('version="1.0"', 'version="9.9"', 1))
    with pytest.raises(SSPError, match="validate|version"):
        read_system(good)

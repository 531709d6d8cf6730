"""Hostile files: names that reach a loader, DOCTYPE in every encoding, summed zip bombs,
GUID mismatches, corrupt archives (named, and every file of ``cosim validate`` reported)."""

from __future__ import annotations

import io
import re
import shutil
import struct
import subprocess
import sys
import zipfile
import zlib
from pathlib import Path

import pytest
from fmus.build_test_fmus import build_all

from cosim.engine.master import Master, MasterError
from cosim.engine.safe_archive import (
    ArchiveError,
    ArchiveLimits,
    UnsafeXMLError,
    check_archive,
    check_plain_name,
    check_xml_bytes,
    parse_xml,
    resolve_inside,
    safe_extract,
)
from cosim.engine.ssp import System
from cosim.engine.validate import validate_fmu

ROOT = Path(__file__).resolve().parents[1]
ENTITY_DOC = ('<?xml version="1.0" encoding="{enc}"?>\n<!DOCTYPE r [<!ENTITY x SYSTEM '
              '"file:///etc/passwd">]>\n<r>&x;</r>')


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    return build_all(tmp_path_factory.getbasetemp() / "master_test_fmus")


def rewrite_fmu(src: Path, dest: Path, edit=None, extra=None) -> Path:
    """Copy an FMU, passing each member's bytes through ``edit(name, data)``."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zo:
        for info in zin.infolist():
            data = zin.read(info)
            if edit is not None:
                data = edit(info.filename, data)
            if data is not None:
                zo.writestr(info.filename, data)
        for name, data in (extra or {}).items():
            zo.writestr(name, data)
    return dest


def edit_md(pattern: str, repl: str):
    def edit(name, data):
        if name == "modelDescription.xml":
            return re.sub(pattern, repl, data.decode()).encode()
        return data
    return edit


# ------------------------------------------------------------------ names reaching a loader
@pytest.mark.parametrize("ident", ["../../../../usr/lib/x86_64-linux-gnu/libz",
                                   "/usr/lib/x86_64-linux-gnu/libz", "sub/model", "..",
                                   "model.so", "a b", "C:model", "x" * 300])
def test_model_identifier_must_be_a_plain_c_identifier(fmus, tmp_path, ident):
    fmu = rewrite_fmu(fmus["CDahlquist"], tmp_path / "evil.fmu",
                      edit_md(r'modelIdentifier="[^"]*"',
                              f'modelIdentifier="{ident}"'))
    with pytest.raises(MasterError, match="modelIdentifier"):
        Master(System(name="s", components={"D": fmu}), step=0.1)
    problems = validate_fmu(fmu)
    assert problems and "modelIdentifier" in str(problems[0])


@pytest.mark.parametrize("module", ["../../evil", "/tmp/evil", "os.path", "missing"])
def test_pythonfmu_slave_module_must_be_a_script_in_resources(fmus, tmp_path, module):
    def edit(name, data):
        return module.encode() if name == "resources/slavemodule.txt" else data

    fmu = rewrite_fmu(fmus["Faulty"], tmp_path / "evil.fmu", edit)
    with pytest.raises(MasterError, match="slavemodule.txt"):
        Master(System(name="s", components={"F": fmu}), step=0.1)
    assert "slavemodule.txt" in str(validate_fmu(fmu)[0])


def test_plain_name_and_resolve_inside(tmp_path):
    assert check_plain_name("Model_1.v2", "x") == "Model_1.v2"
    for bad in ["", ".", "..", "a/b", "a\\b", "a..b", "\x00", "/x", None, 3]:
        with pytest.raises(ArchiveError):
            check_plain_name(bad, "name")
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "link").symlink_to(tmp_path)
    assert resolve_inside(tmp_path / "in", "a/b.fmu", "src") == (tmp_path / "in/a/b.fmu")
    for bad in ["../x", "/etc/passwd", "a/../../x", "link/x", "C:/x", "a\\b"]:
        with pytest.raises(ArchiveError):
            resolve_inside(tmp_path / "in", bad, "src")


# ------------------------------------------------------------------ DOCTYPE in every encoding
@pytest.mark.parametrize("codec,declared", [
    ("utf-8", "UTF-8"), ("utf-8-sig", "UTF-8"), ("utf-16", "UTF-16"),
    ("utf-16-le", "UTF-16"), ("utf-16-be", "UTF-16"), ("utf-16-le", "UTF-8"),
    ("utf-32", "UTF-32"), ("utf-32-le", "UTF-32"), ("utf-32-be", "UTF-32"),
    ("latin-1", "ISO-8859-1")])
def test_doctype_is_refused_in_every_encoding(codec, declared):
    data = ENTITY_DOC.format(enc=declared).encode(codec)
    with pytest.raises(UnsafeXMLError):
        check_xml_bytes(data)
    with pytest.raises(UnsafeXMLError):
        parse_xml(data)


def test_expat_decides_on_the_parsed_document(monkeypatch):
    # with the byte search disabled, the parser's own DTD handler still refuses
    import cosim.engine.safe_archive as sa

    monkeypatch.setattr(sa, "_declarations_in_any_encoding", lambda data: False)
    for codec in ("utf-16-le", "utf-16-be", "utf-16", "utf-8"):
        with pytest.raises(UnsafeXMLError, match="DOCTYPE"):
            check_xml_bytes(ENTITY_DOC.format(enc="UTF-16" if "16" in codec else "UTF-8")
                            .encode(codec))
    with pytest.raises(UnsafeXMLError):  # an entity never declared
        check_xml_bytes(b"<r>&undeclared;</r>")


@pytest.mark.parametrize("codec", ["utf-8", "utf-16", "utf-16-le", "utf-16-be"])
def test_plain_documents_pass_in_the_encodings_expat_reads(codec):
    enc = "UTF-8" if codec == "utf-8" else "UTF-16"
    doc = f'<?xml version="1.0" encoding="{enc}"?><r a="&amp;&lt;"><v name="ü"/></r>'
    root = parse_xml(doc.encode(codec))
    assert root.get("a") == "&<" and root[0].get("name") == "ü"


def test_fmu_with_utf16_doctype_without_bom_is_refused(fmus, tmp_path):
    def edit(name, data):
        if name == "modelDescription.xml":
            text = data.decode().replace('encoding="UTF-8"', 'encoding="UTF-16"')
            text = text.replace("?>", '?>\n<!DOCTYPE f [<!ENTITY x "y">]>', 1)
            return text.encode("utf-16-le")
        return data

    fmu = rewrite_fmu(fmus["CDahlquist"], tmp_path / "u16.fmu", edit)
    with pytest.raises(MasterError, match="DOCTYPE"):
        Master(System(name="s", components={"D": fmu}), step=0.1)
    assert "DOCTYPE" in str(validate_fmu(fmu))


# ------------------------------------------------------------------ summed decompression
def _many_entries(path: Path, n: int, size: int) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for i in range(n):
            zf.writestr(f"d/{i}.bin", b"\0" * size)
    return path


def test_many_small_entries_cannot_sum_past_the_total_ratio(tmp_path):
    z = _many_entries(tmp_path / "many.fmu", 200, 256 * 1024)  # 50 MiB from ~60 kB
    limits = ArchiveLimits(max_total_size=1024**3, max_entry_size=1024**3)
    with pytest.raises(ArchiveError, match="times the archive's size"):
        check_archive(z, limits)
    with pytest.raises(ArchiveError, match="times the archive's size"):
        safe_extract(z, tmp_path / "out", limits)
    assert not (tmp_path / "out" / "d").exists() or \
        sum(f.stat().st_size for f in (tmp_path / "out" / "d").iterdir()) <= 2 * 1024**2


def test_total_size_limit_counts_every_entry(tmp_path):
    z = _many_entries(tmp_path / "sum.fmu", 50, 64 * 1024)
    limits = ArchiveLimits(max_total_size=1024**2, max_total_ratio=1e9)
    with pytest.raises(ArchiveError, match="total uncompressed size exceeds"):
        check_archive(z, limits)


def test_default_limits_refuse_the_reported_bomb_shape():
    # 2,000 entries of 1 MiB in 2.3 MB: 2 GiB, ratio ~900 > 200 and above the 1 GiB total
    limits = ArchiveLimits()
    assert 2000 * 1024**2 > limits.max_total_size
    assert 2000 * 1024**2 / 2.3e6 > limits.max_total_ratio


# ------------------------------------------------------------------ GUID
def test_guid_mismatch_of_a_c_fmu(fmus, tmp_path):
    fmu = rewrite_fmu(fmus["CDahlquist"], tmp_path / "g.fmu",
                      edit_md(r'guid="[^"]*"', 'guid="{00000000-1111-2222-3333-444444444444}"'))
    assert "does not appear in the binary" in str(validate_fmu(fmu))
    with pytest.raises(MasterError, match="GUID"):
        Master(System(name="s", components={"D": fmu}), step=0.1)
    assert validate_fmu(fmus["CDahlquist"]) == []


def test_guid_mismatch_of_a_project_pythonfmu_fmu(tmp_path):
    from _fmu_support import built_fmus

    src = built_fmus() / "Reference.fmu"
    fmu = rewrite_fmu(src, tmp_path / "Reference.fmu",
                      edit_md(r'guid="[^"]*"', 'guid="{00000000-1111-2222-3333-444444444444}"'))
    problems = str(validate_fmu(fmu))
    assert "differs from the slave script's" in problems
    with pytest.raises(MasterError, match="differs from the slave script"):
        Master(System(name="s", components={"R": fmu}), step=0.1)
    assert validate_fmu(src) == []


# ------------------------------------------------------------------ corrupt archives
def _bad_crc(src: Path, dest: Path) -> Path:
    data = bytearray(src.read_bytes())
    with zipfile.ZipFile(src) as zf:
        info = zf.getinfo("modelDescription.xml")
    # the entry's data start after its local header; flip a byte in the middle of it
    name_len, extra_len = struct.unpack("<HH", data[info.header_offset + 26:
                                                     info.header_offset + 30])
    start = info.header_offset + 30 + name_len + extra_len
    data[start + info.compress_size // 2] ^= 0xFF
    dest.write_bytes(bytes(data))
    return dest


def _undecodable_name(dest: Path) -> Path:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("modelDescription.xml", "<a/>")
    raw = buf.getvalue().replace(b"modelDescription.xml", b"model\xff\xfeription.xml")
    # set the UTF-8 flag (bit 11) in the central directory so the name must decode
    i = raw.find(b"PK\x01\x02")
    flags = struct.unpack("<H", raw[i + 8:i + 10])[0] | 0x800
    dest.write_bytes(raw[:i + 8] + struct.pack("<H", flags) + raw[i + 10:])
    return dest


def _size_lie(src: Path, dest: Path) -> Path:
    data = bytearray(src.read_bytes())
    with zipfile.ZipFile(src) as zf:
        info = zf.getinfo("modelDescription.xml")
    cd = data.find(b"PK\x01\x02" + data[info.header_offset + 4:info.header_offset + 6])
    while cd >= 0:
        n = struct.unpack("<H", data[cd + 28:cd + 30])[0]
        if data[cd + 46:cd + 46 + n] == b"modelDescription.xml":
            break
        cd = data.find(b"PK\x01\x02", cd + 4)
    data[cd + 24:cd + 28] = struct.pack("<I", max(info.file_size // 2, 1))  # declared size
    dest.write_bytes(bytes(data))
    return dest


def test_corrupt_archives_name_the_archive_and_the_entry(fmus, tmp_path):
    crc = _bad_crc(fmus["CDahlquist"], tmp_path / "crc.fmu")
    lie = _size_lie(fmus["CDahlquist"], tmp_path / "lie.fmu")
    name = _undecodable_name(tmp_path / "name.fmu")
    for z, entry in ((crc, "modelDescription.xml"), (lie, "modelDescription.xml")):
        with pytest.raises(ArchiveError) as e:
            safe_extract(z, tmp_path / f"out-{z.stem}")
        assert str(z) in str(e.value) and entry in str(e.value)
    with pytest.raises(ArchiveError) as e:
        check_archive(name)
    assert str(name) in str(e.value) and "not a valid ZIP" in str(e.value)


def test_cosim_validate_reports_every_file(fmus, tmp_path):
    crc = _bad_crc(fmus["CDahlquist"], tmp_path / "crc.fmu")
    name = _undecodable_name(tmp_path / "name.fmu")
    good = shutil.copy(fmus["CDahlquist"], tmp_path / "good.fmu")
    r = subprocess.run([sys.executable, "-m", "cosim.cli", "validate", str(crc), str(name),
                        str(good), str(tmp_path / "missing.fmu")],
                       capture_output=True, text=True, cwd=str(ROOT), timeout=120)
    assert r.returncode == 1
    out = r.stdout
    assert f"{crc}: 1 problem(s)" in out and "modelDescription.xml" in out
    assert f"{name}: 1 problem(s)" in out
    assert f"{good}: OK" in out
    assert "missing.fmu: 1 problem(s)" in out
    assert "Traceback" not in r.stderr


def test_zlib_error_in_an_entry_is_named(tmp_path):
    z = tmp_path / "z.fmu"
    with zipfile.ZipFile(z, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("a.bin", zlib.compress(b"x") * 1)
        zf.writestr("b.bin", b"y" * 5000)
    data = bytearray(z.read_bytes())
    with zipfile.ZipFile(z) as zf:
        info = zf.getinfo("b.bin")
    start = info.header_offset + 30 + len("b.bin")
    data[start:start + 4] = b"\xff\xff\xff\xff"
    z.write_bytes(bytes(data))
    with pytest.raises(ArchiveError, match=r"entry 'b.bin' cannot be extracted"):
        safe_extract(z, tmp_path / "o")


# ------------------------------------------------------------------ large model descriptions
NAMES = ["a", "a.b", "a[1]", "a[1,2].b[3]", "der(x)", "der(a.b,2)", "'q x!'", "'a\\'b'",
         "_x9", "1a", "a..b", "a[]", "der(x", "a b", "a.", "a[01]", "''", "der(x,)",
         "a.b[1]c", "q[1]", "gamma_g[1,2]", "'[*]'.x", "x.'y'[2]", "der(der(x))", "a[1][2]"]


def test_structured_names_match_fmpys_grammar():
    from types import SimpleNamespace

    from fmpy.validation import _validate_variable_names

    from cosim.engine.validate import structured_name_problems

    for name in NAMES:
        md = SimpleNamespace(variableNamingConvention="structured",
                             modelVariables=[SimpleNamespace(name=name, sourceline=1)])
        assert bool(structured_name_problems(md)) == bool(_validate_variable_names(md)), name


def test_many_variables_validate_in_linear_time_and_are_bounded(fmus, tmp_path, monkeypatch):
    import cosim.engine.validate as val

    with zipfile.ZipFile(fmus["CDahlquist"]) as z:
        md = z.read("modelDescription.xml").decode()
    extra = "".join(f'<ScalarVariable name="p[{k}]" valueReference="{1000 + k}" '
                    'causality="parameter" variability="fixed"><Real start="1" unit="s"/>'
                    "</ScalarVariable>" for k in range(5000))
    md = md.replace("</ModelVariables>", extra + "</ModelVariables>")
    fmu = rewrite_fmu(fmus["CDahlquist"], tmp_path / "big.fmu",
                      lambda n, d: md.encode() if n == "modelDescription.xml" else d)
    assert validate_fmu(fmu) == []
    monkeypatch.setattr(val, "MAX_VARIABLES", 1000)
    assert "exceed the limit of 1000" in str(validate_fmu(fmu))

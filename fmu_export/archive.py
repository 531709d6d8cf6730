"""The deterministic rewrite of a built FMU archive.

pythonfmu writes a timestamped, pretty-printed model description and a zip with the build's
file times. :func:`rewrite_archive` sets the build's GUID, drops the generation timestamp,
re-indents the XML and writes the archive with sorted entries, fixed timestamps, fixed
permissions and ZIP_DEFLATED compression, so the same sources give the same bytes. It also puts
the project's export library in place of pythonfmu's binaries.
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from xml.dom.minidom import parseString
from xml.etree import ElementTree as ET

__all__ = ["ZIP_DATE", "rewrite_archive"]

#: The timestamp of every archive entry.
ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def rewrite_archive(src: Path, dest: Path, guid: str,
                    binaries: dict[str, bytes] | None = None) -> None:
    """Deterministic, compressed copy of a pythonfmu archive (GUID set, no timestamp).

    With ``binaries`` (archive name -> bytes), every ``binaries/`` entry of ``src`` (pythonfmu's
    export library) is dropped and these are written instead.
    """
    entries: dict[str, bytes] = {}
    with zipfile.ZipFile(src) as zin:
        for info in zin.infolist():
            if info.is_dir() or "__pycache__" in info.filename:
                continue
            if binaries is not None and info.filename.startswith("binaries/"):
                continue
            entries[info.filename] = zin.read(info)
    entries.update(binaries or {})
    md = ET.fromstring(entries["modelDescription.xml"])
    for el in md.iter():  # drop the whitespace of pythonfmu's pretty-printing before re-indenting
        if el.text is not None and not el.text.strip():
            el.text = None
        if el.tail is not None and not el.tail.strip():
            el.tail = None
    md.set("guid", guid)
    md.attrib.pop("generationDateAndTime", None)
    xml = parseString(ET.tostring(md, encoding="UTF-8")).toprettyxml(indent="  ", encoding="UTF-8")
    entries["modelDescription.xml"] = xml
    tmp = dest.with_suffix(".fmu.part")
    with zipfile.ZipFile(tmp, "w") as zout:
        for arcname in sorted(entries):
            zi = zipfile.ZipInfo(arcname, date_time=ZIP_DATE)
            zi.compress_type = zipfile.ZIP_DEFLATED
            zi.external_attr = 0o644 << 16
            zi.create_system = 3
            zout.writestr(zi, entries[arcname], compresslevel=9)
    tmp.replace(dest)

"""Safe handling of untrusted FMU and SSP archives and XML files.

FMU (``.fmu``) and SSP (``.ssp``) files are ZIP archives that this project opens on a user's
request, possibly from an unknown source.  Everything here treats them as hostile:

* :func:`safe_extract` rejects entries that would land outside the target folder (``..``,
  absolute paths, drive letters, backslashes), symbolic links and other special entries, and
  enforces limits on the entry count, on each entry's and on the total uncompressed size (zip
  bombs).  Sizes are checked against the central directory *and* while decompressing, so a
  forged header cannot smuggle in more data.
* :func:`check_xml_bytes` / :func:`parse_xml` parse XML without external entities: with
  ``defusedxml`` when it is installed, otherwise with :mod:`xml.etree.ElementTree` after
  rejecting any ``<!DOCTYPE`` / ``<!ENTITY`` declaration (no legitimate FMI or SSP file needs one).
* :func:`check_archive_xml` runs that check over every XML member of an archive before another
  library (fmpy, libcosim) parses it.
"""

from __future__ import annotations

import os
import re
import stat
import zipfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from xml.etree import ElementTree as ET

__all__ = [
    "ArchiveError",
    "UnsafeXMLError",
    "ArchiveLimits",
    "DEFAULT_LIMITS",
    "check_archive",
    "safe_extract",
    "check_xml_bytes",
    "parse_xml",
    "parse_xml_file",
    "check_archive_xml",
    "check_xml_file",
]

try:  # pragma: no cover - depends on the environment
    import defusedxml.ElementTree as _DET  # type: ignore[import-not-found]

    HAVE_DEFUSEDXML = True
except ImportError:  # pragma: no cover - depends on the environment
    _DET = None
    HAVE_DEFUSEDXML = False


class ArchiveError(Exception):
    """An archive is malformed, unsafe or too large."""


class UnsafeXMLError(Exception):
    """An XML document declares a DOCTYPE or entities, or is not well formed."""


@dataclass(frozen=True)
class ArchiveLimits:
    """Limits applied when opening an untrusted archive.

    Attributes
    ----------
    max_entries : int
        Largest number of entries (files and folders).
    max_total_size : int
        Largest sum of uncompressed sizes, in bytes.
    max_entry_size : int
        Largest uncompressed size of one entry, in bytes.
    max_ratio : float
        Largest compression ratio (uncompressed / compressed) for entries above 1 MiB.
    """

    max_entries: int = 20_000
    max_total_size: int = 2 * 1024**3
    max_entry_size: int = 1024**3
    max_ratio: float = 1000.0


DEFAULT_LIMITS = ArchiveLimits()

_DRIVE = re.compile(r"^[A-Za-z]:")
_XML_DECL = re.compile(rb"<!\s*(DOCTYPE|ENTITY)", re.IGNORECASE)


def _check_name(name: str, archive: str) -> PurePosixPath:
    if "\\" in name:
        raise ArchiveError(f"{archive}: entry {name!r} contains a backslash")
    if "\x00" in name:
        raise ArchiveError(f"{archive}: entry {name!r} contains a NUL character")
    if name.startswith("/") or _DRIVE.match(name):
        raise ArchiveError(f"{archive}: entry {name!r} has an absolute path")
    p = PurePosixPath(name)
    if any(part == ".." for part in p.parts):
        raise ArchiveError(f"{archive}: entry {name!r} escapes the target folder")
    return p


def _entry_kind(info: zipfile.ZipInfo) -> str:
    mode = (info.external_attr >> 16) & 0xFFFF
    if mode and stat.S_ISLNK(mode):
        return "symlink"
    if mode and not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)) and stat.S_IFMT(mode):
        return "special"
    return "dir" if info.is_dir() else "file"


def check_archive(
    path: str | os.PathLike, limits: ArchiveLimits = DEFAULT_LIMITS
) -> list[zipfile.ZipInfo]:
    """Check the central directory of a ZIP archive without extracting it.

    Parameters
    ----------
    path : path-like
        The archive.
    limits : ArchiveLimits
        Size and count limits.

    Returns
    -------
    list of zipfile.ZipInfo
        The entries, in archive order.

    Raises
    ------
    ArchiveError
        Not a ZIP file, an unsafe entry name, a symlink or special file, or a limit exceeded.
    """
    name = os.fspath(path)
    if not os.path.isfile(name):
        raise ArchiveError(f"{name}: no such file")
    try:
        with zipfile.ZipFile(name) as zf:
            infos = zf.infolist()
    except (zipfile.BadZipFile, OSError) as e:
        raise ArchiveError(f"{name}: not a valid ZIP archive ({e})") from None
    if len(infos) > limits.max_entries:
        raise ArchiveError(
            f"{name}: {len(infos)} entries exceed the limit of {limits.max_entries}"
        )
    total = 0
    seen: set[str] = set()
    for info in infos:
        _check_name(info.filename, name)
        kind = _entry_kind(info)
        if kind == "symlink":
            raise ArchiveError(f"{name}: entry {info.filename!r} is a symbolic link")
        if kind == "special":
            raise ArchiveError(f"{name}: entry {info.filename!r} is not a regular file")
        key = info.filename.rstrip("/")
        if key in seen and kind == "file":
            raise ArchiveError(f"{name}: duplicate entry {info.filename!r}")
        seen.add(key)
        if info.file_size > limits.max_entry_size:
            raise ArchiveError(
                f"{name}: entry {info.filename!r} ({info.file_size} bytes) exceeds the "
                f"per-entry limit of {limits.max_entry_size} bytes"
            )
        if info.file_size > 1024**2 and info.compress_size > 0:
            if info.file_size / info.compress_size > limits.max_ratio:
                raise ArchiveError(
                    f"{name}: entry {info.filename!r} has a suspicious compression ratio "
                    f"({info.file_size / info.compress_size:.0f}:1, zip bomb?)"
                )
        total += info.file_size
        if total > limits.max_total_size:
            raise ArchiveError(
                f"{name}: total uncompressed size exceeds the limit of "
                f"{limits.max_total_size} bytes (zip bomb?)"
            )
    return infos


def safe_extract(
    path: str | os.PathLike,
    target: str | os.PathLike,
    limits: ArchiveLimits = DEFAULT_LIMITS,
) -> Path:
    """Extract a ZIP archive into ``target`` after checking it (see :func:`check_archive`).

    Data are copied in chunks and counted while decompressing, so an entry whose real size
    exceeds its declared size is rejected too.  Extracted files get mode 0o644 (0o755 for
    files under ``binaries/``), never the archive's mode bits.

    Parameters
    ----------
    path : path-like
        The archive.
    target : path-like
        Destination folder (created if needed).
    limits : ArchiveLimits
        Size and count limits.

    Returns
    -------
    pathlib.Path
        The resolved destination folder.
    """
    infos = check_archive(path, limits)
    name = os.fspath(path)
    root = Path(target).resolve()
    root.mkdir(parents=True, exist_ok=True)
    total = 0
    with zipfile.ZipFile(name) as zf:
        for info in infos:
            rel = _check_name(info.filename, name)
            dest = (root / Path(*rel.parts)).resolve() if rel.parts else root
            if dest != root and root not in dest.parents:
                raise ArchiveError(f"{name}: entry {info.filename!r} escapes the target folder")
            if info.is_dir():
                dest.mkdir(parents=True, exist_ok=True)
                continue
            dest.parent.mkdir(parents=True, exist_ok=True)
            if dest.is_symlink():
                raise ArchiveError(f"{name}: entry {info.filename!r} would overwrite a link")
            written = 0
            with zf.open(info) as src, open(dest, "wb") as out:
                while True:
                    chunk = src.read(1 << 20)
                    if not chunk:
                        break
                    written += len(chunk)
                    total += len(chunk)
                    if written > max(info.file_size, 0) or written > limits.max_entry_size:
                        raise ArchiveError(
                            f"{name}: entry {info.filename!r} is larger than declared"
                        )
                    if total > limits.max_total_size:
                        raise ArchiveError(
                            f"{name}: total uncompressed size exceeds the limit of "
                            f"{limits.max_total_size} bytes (zip bomb?)"
                        )
                    out.write(chunk)
            mode = 0o755 if rel.parts and rel.parts[0] == "binaries" else 0o644
            os.chmod(dest, mode)
    return root


def check_xml_bytes(data: bytes, where: str = "XML document") -> None:
    """Reject XML that declares a DOCTYPE or entities.

    Parameters
    ----------
    data : bytes
        The document.
    where : str
        Name used in the error message.

    Raises
    ------
    UnsafeXMLError
        A ``<!DOCTYPE`` or ``<!ENTITY`` declaration is present.
    """
    probe = data
    if data[:2] in (b"\xff\xfe", b"\xfe\xff"):
        try:
            probe = data.decode("utf-16").encode("utf-8")
        except UnicodeDecodeError:
            raise UnsafeXMLError(f"{where}: undecodable UTF-16 document") from None
    if _XML_DECL.search(probe):
        raise UnsafeXMLError(
            f"{where}: DOCTYPE/ENTITY declarations are not allowed (external or recursive "
            "entities could read files or exhaust memory)"
        )


def parse_xml(data: bytes, where: str = "XML document") -> ET.Element:
    """Parse XML bytes safely and return the root element.

    Parameters
    ----------
    data : bytes
        The document.
    where : str
        Name used in error messages.

    Returns
    -------
    xml.etree.ElementTree.Element
        The root element.

    Raises
    ------
    UnsafeXMLError
        DOCTYPE/ENTITY declarations, or malformed XML.
    """
    check_xml_bytes(data, where)
    try:
        if _DET is not None:  # pragma: no cover - depends on the environment
            return _DET.fromstring(data, forbid_dtd=True)
        return ET.fromstring(data)
    except ET.ParseError as e:
        raise UnsafeXMLError(f"{where}: malformed XML ({e})") from None
    except Exception as e:  # defusedxml's own exceptions
        raise UnsafeXMLError(f"{where}: {e}") from None


def check_xml_file(path: str | os.PathLike, max_size: int = 256 * 1024**2) -> bytes:
    """Read an XML file, check it with :func:`check_xml_bytes` and return its bytes."""
    p = Path(path)
    if p.is_symlink():
        raise UnsafeXMLError(f"{p}: symbolic links are not accepted")
    size = p.stat().st_size
    if size > max_size:
        raise UnsafeXMLError(f"{p}: {size} bytes exceed the limit of {max_size}")
    data = p.read_bytes()
    check_xml_bytes(data, str(p))
    return data


def parse_xml_file(path: str | os.PathLike) -> ET.Element:
    """Parse an XML file safely (see :func:`parse_xml`)."""
    return parse_xml(check_xml_file(path), str(path))


def check_archive_xml(
    path: str | os.PathLike,
    suffixes: tuple[str, ...] = (".xml", ".ssd", ".ssv", ".ssm", ".ssb"),
    limits: ArchiveLimits = DEFAULT_LIMITS,
) -> None:
    """Check an archive (:func:`check_archive`) and every XML member in it
    (:func:`check_xml_bytes`) without extracting anything to disk."""
    infos = check_archive(path, limits)
    with zipfile.ZipFile(os.fspath(path)) as zf:
        for info in infos:
            if info.is_dir() or not info.filename.lower().endswith(suffixes):
                continue
            with zf.open(info) as f:
                data = f.read(limits.max_entry_size + 1)
            if len(data) > info.file_size:
                raise ArchiveError(f"{path}: entry {info.filename!r} is larger than declared")
            check_xml_bytes(data, f"{path}!{info.filename}")

"""Safe handling of untrusted FMU and SSP archives and XML files.

FMU (``.fmu``) and SSP (``.ssp``) files are ZIP archives that this project opens on a user's
request, possibly from an unknown source.  Everything here treats them as hostile:

* :func:`safe_extract` rejects entries that would land outside the target folder (``..``,
  absolute paths, drive letters, backslashes), symbolic links and other special entries, and
  enforces limits on the entry count, on each entry's and on the total uncompressed size (zip
  bombs).  Sizes are checked against the central directory *and* while decompressing, so a
  forged header cannot smuggle in more data.
* :func:`check_xml_bytes` / :func:`parse_xml` refuse any DOCTYPE or ENTITY declaration (no
  legitimate FMI or SSP file needs one).  The decision is taken on the *parsed* document:
  expat (which detects UTF-8, UTF-16 LE/BE with or without a byte-order mark and the declared
  encoding itself) runs with handlers that abort at the first DOCTYPE, ENTITY or external
  entity reference; a document expat cannot decode (UTF-32, EBCDIC, ...) is refused.  As a
  second line, the raw bytes are searched for the declarations in UTF-8, UTF-16 and UTF-32.
* :func:`check_plain_name` / :func:`resolve_inside`: names read from an untrusted file (an
  FMU's ``modelIdentifier``, a slave module name, a source path) must be plain names that stay
  inside the extracted folder.
* :func:`check_archive_xml` runs that check over every XML member of an archive before another
  library (fmpy, libcosim) parses it.
"""

from __future__ import annotations

import os
import re
import stat
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from xml.etree import ElementTree as ET
from xml.parsers import expat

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
    "check_plain_name",
    "resolve_inside",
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
        Largest compression ratio (uncompressed / compressed) of one entry above
        ``ratio_floor`` bytes.
    max_total_ratio : float
        Largest ratio of the summed uncompressed sizes to the archive's file size, checked
        once the sum exceeds ``ratio_floor`` bytes (many small entries cannot sum past it).
    ratio_floor : int
        Sizes below which ratios are not checked (tiny archives compress well and harm none).
    """

    max_entries: int = 20_000
    max_total_size: int = 1024**3
    max_entry_size: int = 512 * 1024**2
    max_ratio: float = 1000.0
    max_total_ratio: float = 200.0
    ratio_floor: int = 1024**2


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
    except (zipfile.BadZipFile, OSError, EOFError, ValueError, NotImplementedError) as e:
        # UnicodeDecodeError (an entry name that is not valid UTF-8) is a ValueError
        raise ArchiveError(f"{name}: not a valid ZIP archive ({_reason(e)})") from None
    archive_size = max(os.path.getsize(name), 1)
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
        if info.file_size > limits.ratio_floor:
            if info.file_size / max(info.compress_size, 1) > limits.max_ratio:
                raise ArchiveError(
                    f"{name}: entry {info.filename!r} has a suspicious compression ratio "
                    f"({info.file_size / max(info.compress_size, 1):.0f}:1, zip bomb?)"
                )
        total += info.file_size
        _check_total(name, total, archive_size, limits)
    return infos


def _reason(e: BaseException) -> str:
    return (str(e) or type(e).__name__).splitlines()[0]


def _check_total(name: str, total: int, archive_size: int, limits: ArchiveLimits) -> None:
    """Refuse a total uncompressed size above the limit or too large for the archive."""
    if total > limits.max_total_size:
        raise ArchiveError(
            f"{name}: total uncompressed size exceeds the limit of "
            f"{limits.max_total_size} bytes (zip bomb?)"
        )
    if total > limits.ratio_floor and total / archive_size > limits.max_total_ratio:
        raise ArchiveError(
            f"{name}: total uncompressed size ({total} bytes) is more than "
            f"{limits.max_total_ratio:g} times the archive's size ({archive_size} bytes; "
            "zip bomb?)"
        )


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
    archive_size = max(os.path.getsize(name), 1)
    total = 0
    with zipfile.ZipFile(name) as zf:
        for info in infos:
            try:
                total = _extract_entry(zf, info, name, root, total, archive_size, limits)
            except ArchiveError:
                raise
            except (zipfile.BadZipFile, EOFError, ValueError, NotImplementedError,
                    RuntimeError, OSError, zlib.error) as e:
                # bad CRC, truncated data, an unsupported method or encryption, a full disk
                raise ArchiveError(f"{name}: entry {info.filename!r} cannot be extracted "
                                   f"({_reason(e)})") from None
    return root


def _extract_entry(zf: zipfile.ZipFile, info: zipfile.ZipInfo, name: str, root: Path,
                   total: int, archive_size: int, limits: ArchiveLimits) -> int:
    """Extract one checked entry below ``root``; the new running total of bytes written."""
    rel = _check_name(info.filename, name)
    dest = (root / Path(*rel.parts)).resolve() if rel.parts else root
    if dest != root and root not in dest.parents:
        raise ArchiveError(f"{name}: entry {info.filename!r} escapes the target folder")
    if info.is_dir():
        dest.mkdir(parents=True, exist_ok=True)
        return total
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
            _check_total(name, total, archive_size, limits)
            out.write(chunk)
    if written != info.file_size:
        raise ArchiveError(f"{name}: entry {info.filename!r} is shorter than declared "
                           f"({written} of {info.file_size} bytes)")
    mode = 0o755 if rel.parts and rel.parts[0] == "binaries" else 0o644
    os.chmod(dest, mode)
    return total


_ENCODINGS = ("utf-8", "utf-16-le", "utf-16-be", "utf-32-le", "utf-32-be")
_PLAIN = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.+-]{0,199}$")
_C_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,199}$")


class _Refused(Exception):
    pass


def _refuse(*_args: object) -> None:
    raise _Refused


def _wide_pattern(enc: str) -> re.Pattern[bytes]:
    """``<!\\s*(DOCTYPE|ENTITY)`` (any case) as a byte regex for the characters in ``enc``."""
    def char(c: str) -> bytes:
        alts = {c.lower(), c.upper()}
        return b"(?:" + b"|".join(re.escape(a.encode(enc)) for a in sorted(alts)) + b")"

    def word(w: str) -> bytes:
        return b"".join(char(c) for c in w)

    space = b"(?:" + b"|".join(re.escape(c.encode(enc)) for c in " \t\r\n") + b")*"
    return re.compile(word("<!") + space + b"(?:" + word("DOCTYPE") + b"|" + word("ENTITY")
                      + b")")


_WIDE = tuple(_wide_pattern(e) for e in _ENCODINGS)


def _declarations_in_any_encoding(data: bytes) -> bool:
    """True when ``<!DOCTYPE`` or ``<!ENTITY`` appears in the bytes read in any of UTF-8,
    UTF-16 LE/BE or UTF-32 LE/BE (at any offset; one byte-regex search per encoding)."""
    return any(p.search(data) for p in _WIDE)


def check_xml_bytes(data: bytes, where: str = "XML document") -> None:
    """Reject XML that declares a DOCTYPE or entities, or that expat cannot decode.

    The document is parsed with expat (no tree is built) with handlers that abort at a
    DOCTYPE, an ENTITY declaration, an external entity reference or a skipped (undeclared)
    entity, so the decision holds in every encoding expat reads (UTF-8, UTF-16 LE/BE with or
    without a byte-order mark, a declared ISO-8859-1/US-ASCII); an encoding expat refuses
    (UTF-32, EBCDIC, unknown) refuses the document.  The bytes are also searched for the
    declarations in UTF-8, UTF-16 and UTF-32, whatever the declared encoding.

    Parameters
    ----------
    data : bytes
        The document.
    where : str
        Name used in the error message.

    Raises
    ------
    UnsafeXMLError
        A ``<!DOCTYPE`` or ``<!ENTITY`` declaration is present, or the document is not well
        formed in an encoding expat reads.
    """
    refused = UnsafeXMLError(
        f"{where}: DOCTYPE/ENTITY declarations are not allowed (external or recursive "
        "entities could read files or exhaust memory)"
    )
    if _declarations_in_any_encoding(data):
        raise refused
    parser = expat.ParserCreate()
    parser.StartDoctypeDeclHandler = _refuse
    parser.EntityDeclHandler = _refuse
    parser.UnparsedEntityDeclHandler = _refuse
    parser.ExternalEntityRefHandler = _refuse
    parser.SkippedEntityHandler = _refuse
    parser.SetParamEntityParsing(expat.XML_PARAM_ENTITY_PARSING_NEVER)
    try:
        parser.Parse(data, True)
    except _Refused:
        raise refused from None
    except expat.ExpatError as e:
        raise UnsafeXMLError(f"{where}: malformed XML or unsupported encoding ({e})") from None
    except (LookupError, ValueError) as e:  # an encoding name Python does not know
        raise UnsafeXMLError(f"{where}: unsupported encoding ({_reason(e)})") from None


def check_plain_name(value: object, what: str, c_identifier: bool = False) -> str:
    """Return ``value`` when it is a plain file or module name, else raise.

    A plain name has no path separator, no ``..``, no drive, no NUL and at most 200
    characters of ``[A-Za-z0-9_.+-]`` (``c_identifier``: a C identifier, as FMI requires of a
    ``modelIdentifier``).

    Raises
    ------
    ArchiveError
        Naming ``what`` and the value.
    """
    ok = isinstance(value, str) and (_C_IDENT if c_identifier else _PLAIN).match(value) \
        and value not in (".", "..") and ".." not in value
    if not ok:
        kind = "a C identifier" if c_identifier else "a plain name"
        raise ArchiveError(f"{what} {value!r} is not {kind} (letters, digits, '_'"
                           + ("" if c_identifier else ", '.', '+', '-'")
                           + "; at most 200 characters, no path)")
    return value


def resolve_inside(root: str | os.PathLike, rel: str, what: str) -> Path:
    """``root / rel`` resolved (links followed), refused unless it stays inside ``root``.

    Raises
    ------
    ArchiveError
        ``rel`` is absolute, has a drive, a backslash or a NUL, or resolves outside ``root``.
    """
    if not isinstance(rel, str) or not rel or "\x00" in rel or "\\" in rel \
            or rel.startswith("/") or _DRIVE.match(rel):
        raise ArchiveError(f"{what} {rel!r}: must be a relative path inside {root}")
    base = Path(root).resolve()
    dest = (base / rel).resolve()
    if dest != base and base not in dest.parents:
        raise ArchiveError(f"{what} {rel!r}: leaves the folder {base}")
    return dest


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
        return ET.fromstring(data)  # expat, as in the check: no DTD was found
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

"""Build caching of the native FMUs: which are missing or stale, and (re)building those.

A native FMU records the SHA-256 of what it was built from (``VendorAnnotations/Tool
[@name="it2afstc-fmu"]/Build/@source_sha256``: its C sources, the rendered configuration, the
FMU's declaration and the rendering code; see :func:`fmu_export.native_build.native_sources`).
The staleness rule is the pythonfmu FMUs' (:func:`fmu_export.build.outdated`): an FMU is stale
when the hash it records differs from the one a fresh build would record, computed in-process
from today's sources (the declaration is built from the model packages; no other FMU is
needed); the rebuild runs in a child process (:func:`fmu_export.build.build_in_child`).
"""

from __future__ import annotations

import zipfile
from collections.abc import Sequence
from pathlib import Path
from xml.etree import ElementTree as ET

from .build import build_in_child
from .native_build import (
    NATIVE_FMUS,
    declaration_of,
    native_sources,
    output_path,
    parse_platforms,
    platform_folders,
)

__all__ = ["recorded_source_hash", "native_outdated", "ensure_native_built"]

def recorded_source_hash(fmu: str | Path) -> str | None:
    """The source SHA-256 a native FMU records, or None (not a native FMU of this project,
    or not a readable FMU)."""
    build = _recorded_build(fmu)
    return None if build is None else build.get("source_sha256")


def _recorded_build(fmu: str | Path) -> ET.Element | None:
    try:
        with zipfile.ZipFile(fmu) as zf:
            root = ET.fromstring(zf.read("modelDescription.xml"))
    except (OSError, KeyError, zipfile.BadZipFile, ET.ParseError):
        return None
    tools = [t for t in root.iterfind("VendorAnnotations/Tool")  # FMI 2.0
             if t.get("name") == "it2afstc-fmu"]
    tools += [a for a in root.iterfind("Annotations/Annotation")  # FMI 3.0
              if a.get("type") == "it2afstc-fmu"]
    for tool in tools:
        build = tool.find("Build")
        if build is not None and build.get("kind") == "native":
            return build
    return None


def native_outdated(out: str | Path, names: Sequence[str] | None = None,
                    fmi_version: int = 2, platforms: str | Sequence[str] | None = None
                    ) -> list[str]:
    """The standard native FMUs of ``names`` (default all) that are missing under ``out``,
    were built from other sources than today's or for other platforms than ``platforms``
    (default: those whose compilers are present, :func:`~fmu_export.native_build.
    select_platforms`)."""
    out = Path(out)
    folders = " ".join(platform_folders(fmi_version, platforms))
    todo = []
    for name in names or NATIVE_FMUS:
        if name not in NATIVE_FMUS:
            raise ValueError(f"unknown native FMU {name!r}; known: {sorted(NATIVE_FMUS)}")
        build = _recorded_build(output_path(out, name, fmi_version))
        recorded = None if build is None else build.get("source_sha256")
        if recorded is None or build.get("platforms") != folders or \
                native_sources(name, declaration_of(name), fmi_version)[1] != recorded:
            todo.append(name)
    return todo


def ensure_native_built(out: str | Path, names: Sequence[str] | None = None,
                        fmi_version: int = 2, timeout: float = 900.0,
                        platforms: str | Sequence[str] | None = None) -> list[Path]:
    """Build the native FMUs of ``names`` that :func:`native_outdated` reports, with
    ``build_fmus.py --native`` in a child process; returns the FMUs (re)built."""
    todo = native_outdated(out, names, fmi_version, platforms)
    if todo:
        build_in_child(out, todo, native=True, fmi_version=fmi_version, timeout=timeout,
                       platforms=None if platforms is None else list(parse_platforms(platforms)))
    return [output_path(out, n, fmi_version) for n in todo]

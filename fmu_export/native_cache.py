"""Build caching of the native FMUs: which are missing or stale, and (re)building those.

A native FMU records the SHA-256 of what it was built from (``VendorAnnotations/Tool
[@name="it2afstc-fmu"]/Build/@source_sha256``: its C sources, the rendered configuration, the
model-description contract and the build script; see :func:`fmu_export.native_build.
native_sources`). The contract is the pythonfmu FMU of the same name, so the check reads it
from the pythonfmu FMU in the same output folder (``<out>/<Name>.fmu``, which the caller keeps
fresh first, as ``cosim paper`` does) instead of building it again: an up-to-date folder costs
one hash of the sources per FMU.
"""

from __future__ import annotations

import subprocess
import sys
import zipfile
from collections.abc import Sequence
from pathlib import Path
from xml.etree import ElementTree as ET

from .native_build import NATIVE_FMUS, native_sources, output_path

__all__ = ["recorded_source_hash", "native_outdated", "ensure_native_built"]

ROOT = Path(__file__).resolve().parents[1]


def recorded_source_hash(fmu: str | Path) -> str | None:
    """The source SHA-256 a native FMU records, or None (not a native FMU of this project,
    or not a readable FMU)."""
    try:
        with zipfile.ZipFile(fmu) as zf:
            root = ET.fromstring(zf.read("modelDescription.xml"))
    except (OSError, KeyError, zipfile.BadZipFile, ET.ParseError):
        return None
    for tool in root.iterfind("VendorAnnotations/Tool"):
        if tool.get("name") == "it2afstc-fmu":
            build = tool.find("Build")
            if build is not None and build.get("kind") == "native":
                return build.get("source_sha256")
    return None


def native_outdated(out: str | Path, names: Sequence[str] | None = None,
                    fmi_version: int = 2) -> list[str]:
    """The standard native FMUs of ``names`` (default all) that are missing under ``out`` or
    were built from other sources than today's. Needs the pythonfmu FMU ``<out>/<Name>.fmu``
    (the contract); a name without it counts as outdated."""
    out = Path(out)
    todo = []
    for name in names or NATIVE_FMUS:
        if name not in NATIVE_FMUS:
            raise ValueError(f"unknown native FMU {name!r}; known: {sorted(NATIVE_FMUS)}")
        recorded = recorded_source_hash(output_path(out, name, fmi_version))
        contract = out / f"{name}.fmu"
        if recorded is None or not contract.is_file():
            todo.append(name)
            continue
        with zipfile.ZipFile(contract) as zf:
            md = zf.read("modelDescription.xml")
        if native_sources(name, md, fmi_version)[1] != recorded:
            todo.append(name)
    return todo


def ensure_native_built(out: str | Path, names: Sequence[str] | None = None,
                        fmi_version: int = 2, timeout: float = 900.0) -> list[Path]:
    """Build the native FMUs of ``names`` that :func:`native_outdated` reports, with
    ``build_fmus.py --native`` in a child process; returns the FMUs (re)built."""
    todo = native_outdated(out, names, fmi_version)
    if todo:
        proc = subprocess.run([sys.executable, str(ROOT / "build_fmus.py"), "--native", "--fmi",
                               str(fmi_version), "--out", str(out), "--only", *todo],
                              capture_output=True, text=True, cwd=ROOT, timeout=timeout)
        if proc.returncode != 0:
            lines = (proc.stderr.strip() or proc.stdout.strip()).splitlines()
            raise RuntimeError(f"building the native {', '.join(todo)} failed: "
                               f"{lines[-1] if lines else proc.returncode}")
    return [output_path(out, n, fmi_version) for n in todo]

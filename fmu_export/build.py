"""Building the project's pythonfmu FMUs, and the build cache.

Owns the table of standard FMUs (:data:`STANDARD_FMUS`: each FMU's slave class of
:mod:`fmu_export.fmu_slaves`, whose variables come from the FMU's declaration in the model
package it ships), :func:`build_fmu` (one FMU: bundle, pythonfmu's builder, the project's
export library compiled for it in place of pythonfmu's binaries, deterministic rewrite),
:func:`build_all`, and the cache that rebuilds only what changed, with one staleness rule for
both kinds (the hash an FMU records against the one a fresh build would record):
:func:`source_hash`, :func:`recorded_source_hash`, :func:`outdated`, :func:`ensure_built`, and
the one build entry of every cache and campaign, :func:`build_in_child` (``build_fmus.py`` in
a child process). ``build_fmus.py`` is the command line over this module.

Builds are reproducible: the GUID and the unique package name derive from the source hash, the
modelDescription carries no timestamp, and the archive is rewritten deterministically
(:mod:`fmu_export.archive`).
"""

from __future__ import annotations

import json
import re
import sys
import tempfile
import uuid
import zipfile
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

from .archive import rewrite_archive
from .bundle import ROOT, script_text, source_digest, stage_bundle, versions
from .python_export_library import compile_export_library

__all__ = ["STANDARD_FMUS", "build_all", "build_config_fmus", "build_fmu", "build_in_child",
           "ensure_built",
           "load_toml", "outdated", "recorded_source_hash", "source_hash"]

#: The export code every pythonfmu FMU ships (not the native glue).
_EXPORT = ("fmu_export:__init__.py,model_description.py,pythonfmu_adapter.py,declaration.py,"
           "fmu_slaves.py")
#: The module of the pythonfmu slave classes (the FMI side of every FMU).
_SLAVES = "fmu_export.fmu_slaves"

#: Name -> (slave class in :mod:`fmu_export.fmu_slaves`, packages shipped, module holding the
#: class). A package entry "pkg" ships every .py file of pkg; "pkg:a.py,b.py" only those
#: files. Each FMU's variables come from its declaration in the model package it ships.
STANDARD_FMUS: dict[str, tuple[str, tuple[str, ...], str]] = {
    name: (name, (_EXPORT, pkg), _SLAVES) for name, pkg in (
        ("IT2AFSTC", "fmu_controller"), ("FSTC", "fmu_controller"), ("FSMC", "fmu_controller"),
        # presets beyond the paper (issue 13)
        ("IT2AFSTCsmooth", "fmu_controller"), ("IT2AFSTCsmoothnoise", "fmu_controller"),
        ("IT2AFSTCrobustG", "fmu_controller"),
        ("TwoLinkArm", "fmu_plant"), ("Reference", "fmu_plant"), ("Sensor", "fmu_plant"))
}

_NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,63}$")
_LEGACY_MODULES = ("fmu_controller.fmu_slaves", "fmu_plant.fmu_slaves")


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file (tomllib, or tomli on Python < 3.11)."""
    try:
        import tomllib
    except ModuleNotFoundError:  # pragma: no cover - Python 3.10
        import tomli as tomllib
    with open(path, "rb") as f:
        return tomllib.load(f)


def _validate_generic(config: dict[str, Any]) -> None:
    """Fail early (at build time) on a configuration the generic controller rejects."""
    from fmu_controller.declaration import validate_generic_config

    from .model_description import UNIT_DEFINITIONS

    validate_generic_config(config, UNIT_DEFINITIONS)


def build_fmu(name: str, out: str | Path, cls: str | None = None,
              packages: tuple[str, ...] | None = None, module: str | None = None,
              config: dict[str, Any] | None = None) -> Path:
    """Build one FMU ``<out>/<name>.fmu`` and return its path.

    Parameters
    ----------
    name : str
        FMU name = model identifier (letters, digits, underscore).
    out : path
        Output folder (created).
    cls, packages, module : optional
        Base slave class (of :mod:`fmu_export.fmu_slaves`), shipped packages and the module
        holding the class; default from :data:`STANDARD_FMUS`, or the generic controller
        when ``config`` is given (``cls="GenericReference"``: its reference).
    config : dict, optional
        Generic controller configuration (the parsed TOML, see the README): builds a
        ``GenericController`` FMU.
    """
    import pythonfmu
    from pythonfmu import FmuBuilder

    if not (Path(pythonfmu.__file__).parent / "resources" / "binaries").is_dir():
        # an FMU loaded in this process put its bundled copy of pythonfmu (no binaries) first
        raise RuntimeError(f"pythonfmu imported from {pythonfmu.__file__} has no binaries (an "
                           "FMU's bundled copy?); build FMUs in a fresh process")
    if not _NAME_RE.match(name):
        raise ValueError(f"FMU name {name!r} must match {_NAME_RE.pattern}")
    if module in _LEGACY_MODULES:  # the slaves' old home in the model packages
        module = _SLAVES
    if config is not None:
        cls = cls or "GenericController"
        packages = packages or STANDARD_FMUS["IT2AFSTC"][1]
        module = module or _SLAVES
    else:
        if name not in STANDARD_FMUS and cls is None:
            raise ValueError(f"unknown FMU {name!r}; known: {sorted(STANDARD_FMUS)}")
        dcls, dpk, dmod = STANDARD_FMUS.get(name, (cls, packages, module))
        cls, packages, module = cls or dcls, packages or dpk, module or dmod
    extra = json.dumps(config, sort_keys=True) if config is not None else ""
    digest = source_digest(name, packages, extra)
    unique = f"{name}_{digest[:12]}"
    guid = "{" + str(uuid.UUID(digest[:32])) + "}"
    build = dict(versions())
    build.update({"source_sha256": digest, "package": unique, "platforms": "linux64"})
    if config is not None:
        _validate_generic(config)

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="build_fmus_") as td:
        stage = Path(td) / "stage"
        pkg_root = stage_bundle(stage, name, unique, packages, build)
        script = stage / f"{unique}_slave.py"
        script.write_text(script_text(name, unique, module, cls, guid, build, config))
        raw = Path(td) / "raw"
        sys.path.insert(0, str(stage))
        try:
            built = FmuBuilder.build_FMU(
                script, dest=raw, project_files=[pkg_root],
                needsExecutionTool=False,
                canHandleVariableCommunicationStepSize=True,
                canGetAndSetFMUstate=True,
                canSerializeFMUstate=True,
            )
        finally:
            sys.path.remove(str(stage))
            for mod in [m for m in sys.modules if m == unique or m.startswith(unique + ".")
                        or m == script.stem]:
                del sys.modules[mod]
        # this project's export library, not pythonfmu's (issue 15); linux64 only
        lib = compile_export_library(name, Path(td) / "export_library")
        dest = out / f"{name}.fmu"
        rewrite_archive(Path(built), dest, guid,
                        binaries={f"binaries/linux64/{name}.so": lib.read_bytes()})
    return dest


def build_config_fmus(name: str, out: str | Path, config: dict[str, Any],
                      reference: bool = True) -> list[Path]:
    """The FMUs of a TOML configuration: the controller ``<name>.fmu`` and (``reference``)
    the matching reference ``<name>Reference.fmu`` (p channels, derivatives up to n, FMI
    names of the controller's reference inputs; ``GenericReference``)."""
    paths = [build_fmu(name, out, config=config)]
    if reference:
        paths.append(build_fmu(f"{name}Reference", out, cls="GenericReference",
                               packages=STANDARD_FMUS["Reference"][1], config=config))
    return paths


def source_hash(name: str) -> str:
    """The source hash a fresh build of the standard FMU ``name`` would record."""
    _, packages, _ = STANDARD_FMUS[name]
    return source_digest(name, packages, "")


def recorded_source_hash(fmu: str | Path) -> str | None:
    """The ``source_sha256`` a built FMU records in its modelDescription (None if absent)."""
    try:
        with zipfile.ZipFile(fmu) as z:
            root = ET.fromstring(z.read("modelDescription.xml"))
    except (OSError, KeyError, zipfile.BadZipFile, ET.ParseError):
        return None
    build = root.find("VendorAnnotations/Tool[@name='it2afstc-fmu']/Build")
    return None if build is None else build.get("source_sha256")


def outdated(out: str | Path, names: list[str] | None = None) -> list[str]:
    """The standard FMUs of ``names`` missing from ``out`` or stale (their recorded source hash
    differs from that of the current sources)."""
    out = Path(out)
    return [n for n in names or list(STANDARD_FMUS)
            if recorded_source_hash(out / f"{n}.fmu") != source_hash(n)]


def build_in_child(out: str | Path, names: list[str], native: bool = False,
                   fmi_version: int = 2, timeout: float = 900.0,
                   platforms: list[str] | None = None) -> None:
    """The one build entry of the caches: ``build_fmus.py --out OUT --only NAMES`` (with
    ``native``: ``--native --fmi V [--platforms P,...]``) in a child process (a process that
    has loaded a pythonfmu FMU imports the FMU's own pythonfmu copy, which cannot build; a
    build never shares the caller's interpreter state). RuntimeError with the child's last
    error line."""
    import subprocess

    cmd = [sys.executable, str(ROOT / "build_fmus.py"), "--out", str(out), "--only", *names]
    if native:
        cmd[2:2] = ["--native", "--fmi", str(fmi_version)]
        if platforms:
            cmd[2:2] = ["--platforms", ",".join(platforms)]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=timeout)
    if proc.returncode != 0:
        lines = (proc.stderr.strip() or proc.stdout.strip()).splitlines()
        kind = "native " if native else ""
        raise RuntimeError(f"building the {kind}{', '.join(names)} failed: "
                           f"{lines[-1] if lines else proc.returncode}")


def ensure_built(out: str | Path, names: list[str] | None = None) -> list[Path]:
    """Build the standard FMUs of ``names`` that are missing from ``out`` or stale
    (:func:`outdated`), in a child process (:func:`build_in_child`). Returns the FMUs that
    were (re)built."""
    todo = outdated(out, names)
    if todo:
        build_in_child(out, todo)
    return [Path(out) / f"{n}.fmu" for n in todo]


def build_all(out: str | Path = "dist", only: list[str] | None = None) -> list[Path]:
    """Build the standard FMUs (all, or those named in ``only``) into ``out``."""
    names = only or list(STANDARD_FMUS)
    return [build_fmu(n, out) for n in names]

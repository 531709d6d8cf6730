"""Build the native (C) FMUs: FMI 2.0 and FMI 3.0 Co-Simulation FMUs that need no Python.

A native FMU is rendered from the same declaration as the pythonfmu FMU of the same name
(:func:`fmu_export.declaration.declare`, the model package's plain data, built in-process; no
pythonfmu build is involved), so both kinds carry the same variables, value references,
causalities, variabilities, units, start values, DefaultExperiment and ModelStructure:

* the declaration becomes the C variable table ``model_variables.h/.c``
  (:mod:`fmu_export.native_variables`) and the FMI 2.0 or 3.0 model description
  (:func:`native_model_description`: its own GUID, SHA-256 of the sources, the configuration and
  the declaration; generationTool; truthful capabilities, the host's memory callbacks are used;
  ``<SourceFiles>``, FMI 3.0: ``sources/buildDescription.xml``; a vendor annotation naming the
  compilers and the hash);
* the C sources (the shared glue of ``fmu_export/c``, the model file and its code, for the
  controllers the rendered ``controller_config.h``, for the reference of a TOML controller,
  ``<Name>Reference``, ``fmu_plant/c/signal_reference*.c`` and the rendered
  ``signal_reference_config.h``) are compiled with the machine's ``gcc``
  (``-std=c99 -O2 -funroll-loops -fPIC -shared``: unrolling changes no rounding and takes
  about 8 % off the controller's step; hidden visibility except the FMI functions, libc and
  libm only) into ``binaries/linux64`` and cross-compiled with ``x86_64-w64-mingw32-gcc`` (static
  libgcc, no PE timestamp) into ``binaries/win64`` (FMI 3.0: ``x86_64-linux``,
  ``x86_64-windows``, and with ``aarch64-linux-gnu-gcc`` ``aarch64-linux``, which FMI 2.0
  has no folder for); by default every platform of :data:`PLATFORMS` whose compiler is
  present (:func:`select_platforms`), a required set with ``platforms=``; every compiler
  warning fails the build;
* ``sources/`` holds every file needed to compile the FMU again, except the standard FMI
  headers, which the importer provides (as fmpy and the Reference-FMUs do); the archive is
  reproducible (sorted entries, fixed dates).

Output: FMI 2.0 FMUs in ``<out>/native/<Name>.fmu``, FMI 3.0 in ``<out>/native-fmi3/<Name>.fmu``,
next to the pythonfmu FMUs ``<out>/<Name>.fmu`` of the same model identifier.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import uuid
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any
from xml.dom.minidom import parseString
from xml.etree import ElementTree as ET

from .archive import write_archive
from .declaration import Declaration, declare
from .model_description import (
    AUTHOR,
    LICENSE,
    LOG_CATEGORIES,
    VERSION,
    format_value,
    render_model_description,
)
from .native_variables import (
    declared_variables,
    index_macro,
    mangle,
    variables_header,
    variables_source,
)

__all__ = [
    "FMI_VERSIONS",
    "NATIVE_FMUS",
    "PLATFORMS",
    "build_native_all",
    "build_native_fmu",
    "compile_binary",
    "declaration_of",
    "fmi_include",
    "main_native",
    "native_model_description",
    "native_sources",
    "host_platform",
    "output_path",
    "parse_fmi_versions",
    "parse_platforms",
    "platform_compiler",
    "platform_folders",
    "platform_targets",
    "select_platforms",
]

ROOT = Path(__file__).resolve().parents[1]
_C = ROOT / "fmu_export" / "c"

#: FMI versions this build writes.
FMI_VERSIONS = (2, 3)
#: Sub-folder of the output folder per FMI version.
_SUBDIR = {2: "native", 3: "native-fmi3"}
#: Platform -> (cross compiler, shared-library suffix, Debian packages that add it, FMI 2.0
#: binaries folder or None where FMI 2.0 defines none, FMI 3.0 platform tuple).
PLATFORMS: dict[str, tuple[str, str, str, str | None, str]] = {
    "linux64": ("x86_64-linux-gnu-gcc", ".so", "gcc", "linux64", "x86_64-linux"),
    "win64": ("x86_64-w64-mingw32-gcc", ".dll", "gcc-mingw-w64-x86-64", "win64",
              "x86_64-windows"),
    "aarch64-linux": ("aarch64-linux-gnu-gcc", ".so",
                      "gcc-aarch64-linux-gnu libc6-dev-arm64-cross", None, "aarch64-linux"),
}
#: (platform folder, compiler, shared-library suffix) per FMI version: every target this
#: build knows (:func:`select_platforms` picks those whose compilers are present).
_TARGETS = {
    2: tuple((spec[3], spec[0], spec[1]) for spec in PLATFORMS.values() if spec[3]),
    3: tuple((spec[4], spec[0], spec[1]) for spec in PLATFORMS.values()),
}
_GLUE = ("model.h", "model_common.c", "fmu_instance.h", "fmu_instance.c")
_PLANT = ROOT / "fmu_plant" / "c"
#: Name -> the model's own C files (paths relative to the repository).
NATIVE_FMUS: dict[str, tuple[str, ...]] = {
    "TwoLinkArm": ("fmu_plant/c/arm.h", "fmu_plant/c/arm.c", "fmu_plant/c/arm_model.c"),
    "Reference": ("fmu_plant/c/reference.h", "fmu_plant/c/reference.c",
                  "fmu_plant/c/reference_model.c"),
    "Sensor": ("fmu_plant/c/sensor_noise.h", "fmu_plant/c/sensor_ziggurat.h",
               "fmu_plant/c/sensor.h",
               "fmu_plant/c/sensor_noise.c", "fmu_plant/c/sensor_ziggurat.c",
               "fmu_plant/c/sensor.c", "fmu_plant/c/sensor_model.c"),
    "IT2AFSTC": (),  # the controllers: every C file of fmu_controller/c (see _model_files)
    "FSTC": (),
    "FSMC": (),
    "IT2AFSTCsmooth": (),  # the presets beyond the paper (fmu_controller.config.PRESET_NAMES)
    "IT2AFSTCsmoothnoise": (),
    "IT2AFSTCrobustG": (),
}
_CONTROLLERS = ("IT2AFSTC", "FSTC", "FSMC", "IT2AFSTCsmooth", "IT2AFSTCsmoothnoise",
                "IT2AFSTCrobustG")
_CFLAGS = ("-std=c99", "-O2", "-funroll-loops", "-Wall", "-Wextra", "-pedantic",
           "-ffp-contract=off", "-fvisibility=hidden")
_VENDOR = "it2afstc-fmu"


def fmi_include() -> Path:
    """The folder of the standard FMI 2.0 / 3.0 headers that fmpy ships (``fmpy/c-code``)."""
    import fmpy

    return Path(os.path.dirname(fmpy.__file__)) / "c-code"


def parse_fmi_versions(text: str) -> tuple[int, ...]:
    """``"2"``, ``"3"`` or ``"2,3"`` -> the FMI versions; ValueError naming the allowed ones."""
    try:
        versions = tuple(sorted({int(v) for v in str(text).split(",") if v.strip()}))
    except ValueError:
        versions = ()
    if not versions or any(v not in FMI_VERSIONS for v in versions):
        raise ValueError(f"--fmi must be 2, 3 or 2,3, got {text!r}")
    return versions


def output_path(out: str | Path, name: str, fmi_version: int) -> Path:
    """Where the native FMU ``name`` of ``fmi_version`` goes under ``out``."""
    return Path(out) / _SUBDIR[fmi_version] / f"{name}.fmu"


# ----------------------------------------------------------------------------- the declaration

def declaration_of(name: str, config: dict[str, Any] | None = None,
                   reference: bool = False) -> Declaration:
    """The declaration a native FMU is rendered from: the standard FMU ``name``, the
    controller of a TOML ``config`` (``GenericController``) or (``reference``) its reference
    (``GenericReference``), built in-process from the model packages."""
    if reference:
        return declare("GenericReference", config)
    if config is not None:
        from fmu_controller.declaration import validate_generic_config

        from .model_description import UNIT_DEFINITIONS

        validate_generic_config(config, UNIT_DEFINITIONS)
        return declare("GenericController", config)
    return declare(name)


# ----------------------------------------------------------------------------- the sources

#: The C files of a TOML controller's reference FMU <Name>Reference (GenericReference).
SIGNAL_REFERENCE_FILES = ("fmu_plant/c/signal_reference.h", "fmu_plant/c/signal_reference.c",
                          "fmu_plant/c/signal_reference_model.c")


def _model_files(name: str, config: dict[str, Any] | None,
                 reference: bool = False) -> list[Path]:
    if reference:
        return [ROOT / f for f in SIGNAL_REFERENCE_FILES]
    if config is not None or name in _CONTROLLERS:
        from fmu_controller import native_config

        folder = ROOT / "fmu_controller" / "c"
        return [folder / f for f in (*native_config.C_HEADERS, *native_config.C_SOURCES)]
    if name not in NATIVE_FMUS:
        raise ValueError(f"unknown native FMU {name!r}; known: {sorted(NATIVE_FMUS)} "
                         "(or a controller --config)")
    return [ROOT / f for f in NATIVE_FMUS[name]]


def _controller_header(name: str, config: dict[str, Any] | None) -> str:
    """``controller_config.h`` of a controller FMU: the structure of its configuration (the
    paper's for IT2AFSTC/FSTC/FSMC, else the TOML's) and its FMI interface, rendered by
    ``fmu_controller/native_config.py``; ValueError for a structure the C code lacks."""
    from fmu_controller import native_config
    from fmu_controller.declaration import configuration

    if config is not None and "controller" not in config:
        raise ValueError("the controller TOML has no [controller] table")
    cfg, iface, _ = configuration("GenericController" if config is not None else name, config)
    return native_config.render_controller_config(cfg, iface, index_macro)


def _signal_reference_header(config: dict[str, Any], declaration: Declaration) -> str:
    """``signal_reference_config.h`` of the reference FMU of a TOML controller: p, n, the
    sinusoids and steps per channel (the TOML's [reference] table, as its declaration reads
    it) and the index macros of its outputs (their FMI names come from the TOML)."""
    from fmu_plant.declaration import reference_names, signal_reference

    sig = signal_reference(config)
    names = reference_names(config)[0]
    declared = {v.name for v in declaration.variables}
    for nm in names:
        if nm not in declared:
            raise ValueError(f"the reference declaration has no output {nm!r}")
    index = ", ".join(f"R_{mangle(nm)}" for nm in names)
    return "\n".join([
        "/* signal_reference_config.h - generated by fmu_export/native_build.py; do not edit.",
        " * The structure of the reference of a TOML controller (GenericReference). */",
        "#ifndef FMU_PLANT_SIGNAL_REFERENCE_CONFIG_H",
        "#define FMU_PLANT_SIGNAL_REFERENCE_CONFIG_H",
        f"#define SIG_P {sig.p}",
        f"#define SIG_N {sig.n}",
        f"#define SIG_SINES {sig.sines}",
        f"#define SIG_STEPS {sig.steps}",
        f"#define SIG_OUT_INDEX {{{index}}}",
        "#endif /* FMU_PLANT_SIGNAL_REFERENCE_CONFIG_H */",
        ""])


#: The rendering code a native FMU's files and description depend on (in its source hash).
_RENDERING = tuple(ROOT / "fmu_export" / f for f in (
    "native_build.py", "native_variables.py", "model_description.py", "declaration.py"))


def _contract_bytes(declaration: Declaration) -> bytes:
    """The declaration as canonical bytes (part of the source hash)."""
    data = {"model": declaration.model, "description": declaration.description,
            "experiment": declaration.experiment, "units": declaration.units,
            "options": declaration.options,
            "variables": [dataclasses.asdict(v) for v in declaration.variables]}
    return json.dumps(data, sort_keys=True, default=list).encode()


def native_sources(name: str, declaration: Declaration, fmi_version: int,
                   config: dict[str, Any] | None = None,
                   reference: bool = False) -> tuple[dict[str, bytes], str]:
    """The files of ``sources/`` (name -> bytes) and the source SHA-256.

    The hash covers the glue, the model's files, the rendered configuration, the declaration
    (:func:`declaration_of`), the rendering code and the FMI version; the GUID /
    instantiation token written into ``model_variables.h`` derives from it.
    """
    files: dict[str, bytes] = {}
    for f in [*(_C / g for g in _GLUE), _C / f"fmi{fmi_version}_glue.c",
              *_model_files(name, config, reference)]:
        if f.name in files:
            raise ValueError(f"two source files named {f.name}")
        files[f.name] = f.read_bytes()
    if reference:
        files["signal_reference_config.h"] = _signal_reference_header(
            config, declaration).encode()
    elif config is not None or name in _CONTROLLERS:
        files["controller_config.h"] = _controller_header(name, config).encode()
    h = hashlib.sha256()
    h.update(f"{name}\0fmi{fmi_version}\0{'reference' if reference else ''}\0".encode())
    h.update(json.dumps(config, sort_keys=True).encode() + b"\0")
    h.update(_contract_bytes(declaration) + b"\0")
    for f in _RENDERING:
        h.update(f.read_bytes() + b"\0")
    for fname in sorted(files):
        h.update(fname.encode() + b"\0" + files[fname] + b"\0")
    digest = h.hexdigest()
    guid = "{" + str(uuid.UUID(digest[:32])) + "}"
    variables = declared_variables(declaration.variables)
    files["model_variables.h"] = variables_header(variables, name, guid).encode()
    files["model_variables.c"] = variables_source(variables).encode()
    return files, digest


# ----------------------------------------------------------------------------- platforms

def host_platform() -> str | None:
    """The platform of :data:`PLATFORMS` this machine runs (its ``gcc`` builds it), or None."""
    import platform

    if not sys.platform.startswith("linux"):
        return None
    machine = platform.machine().lower()
    return {"x86_64": "linux64", "amd64": "linux64", "aarch64": "aarch64-linux",
            "arm64": "aarch64-linux"}.get(machine)


def platform_compiler(plat: str) -> str:
    """The compiler that builds ``plat`` here: the host's ``gcc`` for the host's platform,
    the cross compiler otherwise."""
    return "gcc" if plat == host_platform() else PLATFORMS[plat][0]


def parse_platforms(text: str | Sequence[str]) -> tuple[str, ...]:
    """``"linux64,win64"`` (or a sequence; FMI 3.0 tuples such as ``x86_64-linux`` accepted)
    -> the platforms in :data:`PLATFORMS` order; ValueError naming the allowed ones."""
    alias = {spec[4]: plat for plat, spec in PLATFORMS.items()}
    items = str(text).split(",") if isinstance(text, str) else list(text)
    chosen = set()
    for item in (i.strip() for i in items):
        if not item:
            continue
        plat = alias.get(item, item)
        if plat not in PLATFORMS:
            raise ValueError(f"--platforms: unknown platform {item!r}; known: "
                             f"{', '.join(PLATFORMS)}")
        chosen.add(plat)
    if not chosen:
        raise ValueError(f"--platforms: no platform given; known: {', '.join(PLATFORMS)}")
    return tuple(p for p in PLATFORMS if p in chosen)


def _missing(plat: str) -> str:
    return (f"{plat}: compiler {platform_compiler(plat)} not found (Debian: apt-get install "
            f"{PLATFORMS[plat][2]})")


def select_platforms(requested: str | Sequence[str] | None = None
                     ) -> tuple[tuple[str, ...], list[str]]:
    """The platforms to build and one line per platform left out.

    ``requested=None``: every platform whose compiler is present (the host's always; a host
    without ``gcc`` raises), and a line naming each one left out and the Debian package that
    adds it. A requested set is required whole: ValueError naming each missing compiler.
    """
    import shutil

    if requested is not None:
        wanted = parse_platforms(requested)
        missing = [_missing(p) for p in wanted if shutil.which(platform_compiler(p)) is None]
        if missing:
            raise ValueError("--platforms: cannot build " + "; ".join(missing))
        return wanted, []
    host = host_platform()
    chosen, notes = [], []
    for plat in PLATFORMS:
        if shutil.which(platform_compiler(plat)) is not None:
            chosen.append(plat)
        elif plat == host:
            raise ValueError(f"cannot build the host's platform {_missing(plat)}")
        else:
            notes.append(f"native build: left out {_missing(plat)}")
    if not chosen:
        raise ValueError("no C compiler for any platform found: " + "; ".join(notes))
    return tuple(chosen), notes


def platform_targets(fmi_version: int, platforms: Sequence[str]
                     ) -> list[tuple[str, str, str]]:
    """(binaries folder, compiler, suffix) of ``platforms`` that FMI ``fmi_version`` defines
    (FMI 2.0 has no folder for aarch64-linux); ValueError when none is left."""
    targets = []
    for plat in platforms:
        compiler, suffix, _, folder2, folder3 = PLATFORMS[plat]
        folder = folder2 if fmi_version == 2 else folder3
        if folder is not None:
            targets.append((folder, platform_compiler(plat), suffix))
    if not targets:
        raise ValueError(f"--platforms {','.join(platforms)}: FMI {fmi_version}.0 defines no "
                         f"binaries folder for {' or '.join(platforms)} (FMI 3.0 does: --fmi 3)")
    return targets


def platform_folders(fmi_version: int, platforms: str | Sequence[str] | None = None
                     ) -> tuple[str, ...]:
    """The binaries folders a build of ``platforms`` (default: :func:`select_platforms`)
    writes for FMI ``fmi_version`` (what the build cache compares)."""
    return tuple(t[0] for t in platform_targets(fmi_version, select_platforms(platforms)[0]))


# ----------------------------------------------------------------------------- compiling

@functools.cache
def _compiler_version(compiler: str) -> str:
    try:
        proc = subprocess.run([compiler, "-dumpfullversion"], capture_output=True, text=True,
                              timeout=60)
    except OSError as exc:
        raise ValueError(f"C compiler {compiler!r} not found ({exc})") from exc
    return f"{compiler} {proc.stdout.strip()}"


def compile_binary(sources: Path, dest: Path, compiler: str = "gcc",
                   include: Path | None = None, windows: bool = False,
                   extra: Sequence[str] = (), strict: bool = True) -> Path:
    """Compile every ``*.c`` of ``sources`` into the shared library ``dest``.

    ``include`` is the folder of the standard FMI headers (default :func:`fmi_include`).
    ``strict``: a compiler warning is an error. Raises ValueError with the compiler's output.
    """
    include = include or fmi_include()
    cfiles = sorted(str(p) for p in Path(sources).glob("*.c"))
    cmd = [compiler, *_CFLAGS, "-shared", "-I", str(sources), "-I", str(include), *cfiles,
           "-o", str(dest)]
    if windows:
        cmd += ["-static-libgcc", "-Wl,--no-insert-timestamp", "-Wl,--disable-auto-image-base"]
    else:
        cmd[1:1] = ["-fPIC"]
        cmd += ["-Wl,--as-needed", "-lm"]
    cmd += ["-s", *extra]
    dest.parent.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    if proc.returncode != 0 or (strict and proc.stderr.strip()):
        raise ValueError(f"compiling {dest.name} with {compiler} failed:\n{proc.stderr.strip()}")
    return dest


# ----------------------------------------------------------------------------- descriptions

def _strip_whitespace(root: ET.Element) -> None:
    for el in root.iter():
        if el.text is not None and not el.text.strip():
            el.text = None
        if el.tail is not None and not el.tail.strip():
            el.tail = None


def _pretty(root: ET.Element) -> bytes:
    _strip_whitespace(root)
    return parseString(ET.tostring(root, encoding="UTF-8")).toprettyxml(indent="  ",
                                                                       encoding="UTF-8")


def _build_info(digest: str, compilers: list[str], fmi_version: int,
                folders: Sequence[str] | None = None) -> dict[str, str]:
    return {"kind": "native", "source_sha256": digest, "compilers": "; ".join(compilers),
            "platforms": " ".join(folders or [t[0] for t in _TARGETS[fmi_version]]),
            "fmi": f"{fmi_version}.0"}


def native_model_description(declaration: Declaration, guid: str, source_files: Sequence[str],
                             build: dict[str, str], fmi_version: int,
                             model_identifier: str | None = None) -> bytes:
    """The native FMU's modelDescription.xml (FMI ``fmi_version``), rendered from its
    declaration (see the module doc); ``model_identifier`` defaults to the declared model."""
    name = model_identifier or declaration.model
    if fmi_version == 2:
        return _pretty(_fmi2_description(declaration, name, guid, source_files, build))
    return _pretty(_fmi3_description(declaration, name, guid, build))


def _generation_tool() -> str:
    return "it2afstc-fmu fmu_export/native_build.py (C99)"


def _fmi2_description(declaration: Declaration, name: str, guid: str,
                      source_files: Sequence[str], build: dict[str, str]) -> ET.Element:
    root = render_model_description(
        declaration.variables, model_name=name, guid=guid,
        description=declaration.description, author=AUTHOR, version=VERSION, license=LICENSE,
        generation_tool=_generation_tool(), cosim_options=declaration.options,
        log_categories=LOG_CATEGORIES, experiment=declaration.experiment, build=build,
        units=declaration.units)
    cs = root.find("CoSimulation")
    cs.set("canNotUseMemoryManagementFunctions", "false")
    cs.set("canGetAndSetFMUstate", "true")
    cs.set("canSerializeFMUstate", "true")
    cs.set("providesDirectionalDerivative", "false")
    sf = ET.SubElement(cs, "SourceFiles")
    for f in source_files:
        if f.endswith(".c"):
            ET.SubElement(sf, "File", {"name": f})
    return root


_FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}


def _fmi3_description(declaration: Declaration, name: str, token: str,
                      build: dict[str, str]) -> ET.Element:
    md2 = render_model_description(
        declaration.variables, model_name=name, guid=token,
        description=declaration.description, author=AUTHOR, version=VERSION, license=LICENSE,
        generation_tool=_generation_tool(), cosim_options={}, log_categories=LOG_CATEGORIES,
        experiment=declaration.experiment, build=build, units=declaration.units)
    attrs = {"fmiVersion": "3.0", "modelName": name, "description": declaration.description,
             "author": AUTHOR, "version": VERSION, "license": LICENSE,
             "instantiationToken": token, "generationTool": _generation_tool(),
             "variableNamingConvention": "structured"}
    root = ET.Element("fmiModelDescription", attrs)
    ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": name,
        "needsExecutionTool": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canGetAndSetFMUState": "true",
        "canSerializeFMUState": "true",
        "providesDirectionalDerivatives": "false",
        "providesAdjointDerivatives": "false",
        "providesPerElementDependencies": "false",
        "canHandleVariableCommunicationStepSize": "true",
        "providesIntermediateUpdate": "false",
        "mightReturnEarlyFromDoStep": "false",
        "canReturnEarlyAfterIntermediateUpdate": "false",
        "hasEventMode": "false",
        "providesEvaluateDiscreteStates": "false",
    })
    for tag in ("UnitDefinitions", "LogCategories", "DefaultExperiment"):
        el = md2.find(tag)
        if el is not None:
            root.append(el)
    variables = declaration.variables
    vr = {v.name: i for i, v in enumerate(variables)}  # value reference = position
    mv = ET.SubElement(root, "ModelVariables")
    ET.SubElement(mv, "Float64", {"name": "time", "valueReference": str(len(variables)),
                                  "causality": "independent", "variability": "continuous",
                                  "description": "simulation time (FMI 3.0's independent "
                                                 "variable; not a variable of the FMI 2.0 FMU)"})
    for i, v in enumerate(variables):
        va = {"name": v.name, "valueReference": str(i)}
        if v.description:
            va["description"] = v.description
        va["causality"] = v.causality
        va["variability"] = v.variability
        if v.causality == "output":
            va["initial"] = v.initial
        if v.unit:
            va["unit"] = v.unit
        for key in ("min", "max"):
            if getattr(v, key) is not None:
                va[key] = format_value(getattr(v, key), v.type)
        start = None
        if v.start is not None and not (v.causality == "output" and v.initial == "calculated"):
            start = format_value(v.start, v.type)
        if start is not None and v.type != "String":
            va["start"] = start
        el = ET.SubElement(mv, _FMI3_TYPE[v.type], va)
        if start is not None and v.type == "String":
            ET.SubElement(el, "Start", {"value": start})
    ms = ET.SubElement(root, "ModelStructure")
    outputs = [v for v in variables if v.causality == "output"]
    for v in outputs:
        ET.SubElement(ms, "Output", {"valueReference": str(vr[v.name]),
                                     "dependencies": " ".join(str(vr[d]) for d in v.depends)})
    for v in outputs:
        if v.initial == "calculated":
            a = {"valueReference": str(vr[v.name])}
            if v.init_depends is not None:
                a["dependencies"] = " ".join(str(vr[d]) for d in v.init_depends)
            ET.SubElement(ms, "InitialUnknown", a)
    ann = ET.SubElement(root, "Annotations")
    a = ET.SubElement(ann, "Annotation", {"type": _VENDOR})
    ET.SubElement(a, "Build", dict(sorted(build.items())))
    return root


def _build_description(name: str, source_files: Sequence[str]) -> bytes:
    root = ET.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
    bc = ET.SubElement(root, "BuildConfiguration", {"modelIdentifier": name})
    sfs = ET.SubElement(bc, "SourceFileSet", {"language": "C99"})
    for f in source_files:
        if f.endswith(".c"):
            ET.SubElement(sfs, "SourceFile", {"name": f})
    ET.SubElement(sfs, "IncludeDirectory", {"name": "."})
    ET.SubElement(bc, "Library", {"name": "m", "description": "the C maths library (libm)"})
    return _pretty(root)


# ----------------------------------------------------------------------------- builds

def _check_name(name: str) -> None:
    import re

    if not re.match(r"^[A-Za-z][A-Za-z0-9_]{0,63}$", name):
        raise ValueError(f"FMU name {name!r} must match ^[A-Za-z][A-Za-z0-9_]{{0,63}}$")


def _build_from_declaration(name: str, declaration: Declaration, out: Path, fmi_version: int,
                            config: dict[str, Any] | None, reference: bool = False,
                            platforms: Sequence[str] | None = None) -> Path:
    if fmi_version not in FMI_VERSIONS:
        raise ValueError(f"fmi_version must be one of {FMI_VERSIONS}, got {fmi_version!r}")
    targets = platform_targets(fmi_version, platforms or select_platforms()[0])
    files, digest = native_sources(name, declaration, fmi_version, config, reference)
    guid = "{" + str(uuid.UUID(digest[:32])) + "}"
    entries: dict[str, bytes] = {f"sources/{f}": data for f, data in files.items()}
    compilers = []
    with tempfile.TemporaryDirectory(prefix="native_build_") as td:
        src = Path(td) / "sources"
        src.mkdir()
        for f, data in files.items():
            (src / f).write_bytes(data)
        for platform, compiler, suffix in targets:
            compilers.append(_compiler_version(compiler))
            binary = Path(td) / platform / f"{name}{suffix}"
            compile_binary(src, binary, compiler, windows=suffix == ".dll")
            entries[f"binaries/{platform}/{name}{suffix}"] = binary.read_bytes()
    build = _build_info(digest, compilers, fmi_version, [t[0] for t in targets])
    entries["modelDescription.xml"] = native_model_description(
        declaration, guid, sorted(files), build, fmi_version, model_identifier=name)
    if fmi_version == 3:
        entries["sources/buildDescription.xml"] = _build_description(name, sorted(files))
    dest = output_path(out, name, fmi_version)
    dest.parent.mkdir(parents=True, exist_ok=True)
    return write_archive(entries, dest)


def build_native_fmu(name: str, out: str | Path, fmi_version: int = 2,
                     config: dict[str, Any] | None = None,
                     platforms: str | Sequence[str] | None = None) -> Path:
    """Build the native FMU ``name`` (FMI ``fmi_version``) under ``out``; return its path.

    Parameters
    ----------
    name : str
        A standard FMU (IT2AFSTC, FSTC, FSMC, TwoLinkArm, Reference) or, with ``config``, the
        name of a controller for another system of the class.
    out : path
        Output folder; the FMU goes to :func:`output_path` (``native/`` or ``native-fmi3/``).
    fmi_version : {2, 3}
    config : dict, optional
        The parsed controller TOML (as ``build_fmus.py --config``).
    platforms : str or sequence of str, optional
        The platforms of :data:`PLATFORMS` to compile, all required (default: those whose
        compilers are present, :func:`select_platforms`).
    """
    _check_name(name)
    if config is None and name not in NATIVE_FMUS:
        raise ValueError(f"unknown native FMU {name!r}; known: {sorted(NATIVE_FMUS)}")
    plats = select_platforms(platforms)[0]
    return _build_from_declaration(name, declaration_of(name, config), Path(out), fmi_version,
                                   config, platforms=plats)


def build_native_all(out: str | Path = "dist", only: Sequence[str] | None = None,
                     fmi_versions: Sequence[int] = (2,),
                     platforms: str | Sequence[str] | None = None) -> list[Path]:
    """Build the standard native FMUs (all, or ``only``) for each of ``fmi_versions`` and
    ``platforms`` (as :func:`build_native_fmu`)."""
    plats = select_platforms(platforms)[0]
    names = list(only or NATIVE_FMUS)
    for n in names:
        if n not in NATIVE_FMUS:
            raise ValueError(f"unknown native FMU {n!r}; known: {sorted(NATIVE_FMUS)}")
    for v in fmi_versions:
        if v not in FMI_VERSIONS:
            raise ValueError(f"FMI version must be one of {FMI_VERSIONS}, got {v!r}")
    for v in fmi_versions:
        platform_targets(v, plats)  # every version has a platform before anything is built
    decls = {n: declaration_of(n) for n in names}
    return _in_parallel([functools.partial(_build_from_declaration, n, decls[n], Path(out), v,
                                           None, platforms=plats)
                         for n in names for v in fmi_versions])


def _in_parallel(builds: Sequence[Callable[[], Path]]) -> list[Path]:
    """Run independent FMU builds on one thread per core (each build's compilers are child
    processes; every build writes its own archive), in order; the first error is raised."""
    with ThreadPoolExecutor(max_workers=max(1, min(len(builds), os.cpu_count() or 1))) as pool:
        futures = [pool.submit(b) for b in builds]
        return [f.result() for f in futures]


def main_native(out: str, only: Sequence[str] | None, fmi: str, config_file: str | None,
                name: str | None, reference: bool = True,
                platforms: str | None = None) -> list[Path]:
    """``build_fmus.py --native ...``: the FMUs built (ValueError/OSError on bad input).

    With ``config_file``: the controller ``<name>`` and (``reference``, as the pythonfmu
    build) its reference ``<name>Reference`` (signal_reference_model.c), per FMI version.
    ``platforms`` (``--platforms``): the required set; by default every platform whose
    compiler is present, with one line on stderr per platform left out."""
    versions = parse_fmi_versions(fmi)
    plats, notes = select_platforms(platforms)
    for v in versions:
        platform_targets(v, plats)
    for line in notes:
        print(line, file=sys.stderr)
    if config_file:
        import tomllib

        with open(config_file, "rb") as f:
            config = tomllib.load(f)
        name = name or config.get("fmu", {}).get("name")
        if not name:
            raise ValueError("--native --config needs --name (or [fmu] name = ... in the TOML)")
        _check_name(name)
        if reference:
            _check_name(f"{name}Reference")
        jobs = [(name, config, False)] + ([(f"{name}Reference", config, True)] if reference
                                          else [])
        decls = {n: declaration_of(n, config, ref) for n, _, ref in jobs}
        return _in_parallel([functools.partial(_build_from_declaration, n, decls[n], Path(out),
                                               v, config, ref, plats)
                             for n, _, ref in jobs for v in versions])
    return build_native_all(out, only, versions, plats)

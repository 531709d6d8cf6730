"""Build the native (C) FMUs: FMI 2.0 and FMI 3.0 Co-Simulation FMUs that need no Python.

Each native FMU has the same variables as the pythonfmu FMU of the same name: that FMU's
``modelDescription.xml`` is the contract. It is built in a child process (``build_fmus``'
pythonfmu build into a temporary folder), then

* its variable table becomes ``model_variables.h/.c`` (:mod:`fmu_export.native_variables`);
* the C sources (the shared glue of ``fmu_export/c``, the model file and its code, for the
  controllers the rendered ``controller_config.h``, for the reference of a TOML controller,
  ``<Name>Reference``, ``fmu_plant/c/signal_reference*.c`` and the rendered
  ``signal_reference_config.h``) are compiled with the machine's ``gcc``
  (``-std=c99 -O2 -fPIC -shared``, hidden visibility except the FMI functions, libc and libm
  only) into ``binaries/linux64`` and cross-compiled with ``x86_64-w64-mingw32-gcc`` (static
  libgcc, no PE timestamp) into ``binaries/win64`` (FMI 3.0: ``x86_64-linux``,
  ``x86_64-windows``); every compiler warning fails the build;
* the model description keeps every variable, value reference, causality, variability, unit,
  start value, DefaultExperiment and ModelStructure, and says what the native FMU is: its own
  GUID (SHA-256 of the sources, the configuration and the contract), generationTool, truthful
  capabilities (the host's memory callbacks are used), ``<SourceFiles>`` (FMI 3.0:
  ``sources/buildDescription.xml``) and a vendor annotation naming the compilers and the hash;
* ``sources/`` holds every file needed to compile the FMU again, except the standard FMI
  headers, which the importer provides (as fmpy and the Reference-FMUs do); the archive is
  reproducible (sorted entries, fixed dates).

Output: FMI 2.0 FMUs in ``<out>/native/<Name>.fmu``, FMI 3.0 in ``<out>/native-fmi3/<Name>.fmu``,
next to the pythonfmu FMUs ``<out>/<Name>.fmu`` of the same model identifier.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import tempfile
import uuid
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any
from xml.dom.minidom import parseString
from xml.etree import ElementTree as ET

from .archive import write_archive
from .native_variables import parse_variables, variables_header, variables_source

__all__ = [
    "FMI_VERSIONS",
    "NATIVE_FMUS",
    "build_native_all",
    "build_native_fmu",
    "compile_binary",
    "fmi_include",
    "main_native",
    "native_model_description",
    "native_sources",
    "output_path",
    "parse_fmi_versions",
]

ROOT = Path(__file__).resolve().parents[1]
_C = ROOT / "fmu_export" / "c"

#: FMI versions this build writes.
FMI_VERSIONS = (2, 3)
#: Sub-folder of the output folder per FMI version.
_SUBDIR = {2: "native", 3: "native-fmi3"}
#: (platform folder, compiler, shared-library suffix) per FMI version and target.
_TARGETS = {
    2: (("linux64", "gcc", ".so"), ("win64", "x86_64-w64-mingw32-gcc", ".dll")),
    3: (("x86_64-linux", "gcc", ".so"), ("x86_64-windows", "x86_64-w64-mingw32-gcc", ".dll")),
}
_GLUE = ("model.h", "model_common.c", "fmu_instance.h", "fmu_instance.c")
_PLANT = ROOT / "fmu_plant" / "c"
#: Name -> the model's own C files (paths relative to the repository).
NATIVE_FMUS: dict[str, tuple[str, ...]] = {
    "TwoLinkArm": ("fmu_plant/c/arm.h", "fmu_plant/c/arm.c", "fmu_plant/c/arm_model.c"),
    "Reference": ("fmu_plant/c/reference.h", "fmu_plant/c/reference.c",
                  "fmu_plant/c/reference_model.c"),
    "IT2AFSTC": (),  # the controllers: every C file of fmu_controller/c (see _model_files)
    "FSTC": (),
    "FSMC": (),
}
_CONTROLLERS = ("IT2AFSTC", "FSTC", "FSMC")
_CFLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-ffp-contract=off",
           "-fvisibility=hidden")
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


# ----------------------------------------------------------------------------- the contract

_CHILD = """
import json, sys
sys.path.insert(0, {root!r})
from fmu_export.build import STANDARD_FMUS, build_fmu
jobs = json.loads({jobs!r})
for job in jobs:
    name, config = job[0], job[1]
    if len(job) > 2 and job[2]:  # the reference of a TOML controller (build_config_fmus)
        build_fmu(name, {out!r}, cls="GenericReference", packages=STANDARD_FMUS["Reference"][1],
                  module="fmu_plant.fmu_slaves", config=config)
    else:
        build_fmu(name, {out!r}, config=config)
"""


def _pythonfmu_descriptions(jobs: Sequence[tuple], timeout: float = 600.0) -> dict[str, bytes]:
    """The modelDescription.xml of the pythonfmu FMU of each (name, config[, reference]),
    built in a child process into a temporary folder (a process that loaded a pythonfmu FMU
    cannot build); ``reference`` true: the ``GenericReference`` of the TOML ``config``."""
    with tempfile.TemporaryDirectory(prefix="native_contract_") as td:
        code = _CHILD.format(root=str(ROOT), out=td, jobs=json.dumps(list(jobs)))
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              timeout=timeout, cwd=ROOT)
        if proc.returncode != 0:
            lines = proc.stderr.strip().splitlines()
            raise ValueError("building the pythonfmu FMU (the model-description contract) "
                             f"failed: {lines[-1] if lines else proc.returncode}")
        out = {}
        for name, *_ in jobs:
            with zipfile.ZipFile(Path(td) / f"{name}.fmu") as z:
                out[name] = z.read("modelDescription.xml")
        return out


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
    from fmu_controller import config as controllers
    from fmu_controller import fmu_slaves, native_config

    if config is None:
        cfg = controllers.paper_config(getattr(fmu_slaves, name).config_name)
        iface = fmu_slaves.ARM_INTERFACE
    else:
        if "controller" not in config:
            raise ValueError("the controller TOML has no [controller] table")
        cfg = controllers.config_from_dict(dict(config["controller"]))
        iface = fmu_slaves._interface_from_config(config, cfg.n, cfg.p, cfg.k)
    return native_config.render_controller_config(cfg, iface)


def _signal_reference_header(config: dict[str, Any], model_description: bytes) -> str:
    """``signal_reference_config.h`` of the reference FMU of a TOML controller: p, n, the
    sinusoids and steps per channel (as GenericReference reads the TOML's [reference]
    table) and the index macros of its outputs (their FMI names come from the TOML)."""
    from fmu_plant.fmu_slaves import GenericReference, reference_names

    cls = type("NativeReference", (GenericReference,), {"fmu_config": json.dumps(config)})
    _, sig = cls._config(cls.__new__(cls))
    names = reference_names(config)[0]
    variables = {v.name: v for v in parse_variables(model_description)}
    for nm in names:
        if nm not in variables:
            raise ValueError(f"the reference contract has no output {nm!r}")
    index = ", ".join(f"R_{_mangle(nm)}" for nm in names)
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


def _mangle(name: str) -> str:
    """The C index-macro stem of an FMI name, as ``fmu_export.native_variables`` makes it."""
    import re

    return re.sub(r"[^A-Za-z0-9_]", "_", name).rstrip("_")


def native_sources(name: str, model_description: bytes, fmi_version: int,
                   config: dict[str, Any] | None = None,
                   reference: bool = False) -> tuple[dict[str, bytes], str]:
    """The files of ``sources/`` (name -> bytes) and the source SHA-256.

    The hash covers the glue, the model's files, the rendered configuration, the contract
    (the pythonfmu model description without its GUID and build annotation) and the FMI
    version; the GUID / instantiation token written into ``model_variables.h`` derives from it.
    """
    files: dict[str, bytes] = {}
    for f in [*(_C / g for g in _GLUE), _C / f"fmi{fmi_version}_glue.c",
              *_model_files(name, config, reference)]:
        if f.name in files:
            raise ValueError(f"two source files named {f.name}")
        files[f.name] = f.read_bytes()
    if reference:
        files["signal_reference_config.h"] = _signal_reference_header(
            config, model_description).encode()
    elif config is not None or name in _CONTROLLERS:
        files["controller_config.h"] = _controller_header(name, config).encode()
    h = hashlib.sha256()
    h.update(f"{name}\0fmi{fmi_version}\0{'reference' if reference else ''}\0".encode())
    h.update(json.dumps(config, sort_keys=True).encode() + b"\0")
    h.update(_contract_bytes(model_description) + b"\0")
    h.update(Path(__file__).read_bytes() + b"\0")
    for fname in sorted(files):
        h.update(fname.encode() + b"\0" + files[fname] + b"\0")
    digest = h.hexdigest()
    guid = "{" + str(uuid.UUID(digest[:32])) + "}"
    variables = parse_variables(model_description)
    files["model_variables.h"] = variables_header(variables, name, guid).encode()
    files["model_variables.c"] = variables_source(variables).encode()
    return files, digest


def _contract_bytes(model_description: bytes) -> bytes:
    root = ET.fromstring(model_description)
    root.attrib.pop("guid", None)
    va = root.find("VendorAnnotations")
    if va is not None:
        root.remove(va)
    return ET.tostring(root)


# ----------------------------------------------------------------------------- compiling

def _compiler_version(compiler: str) -> str:
    try:
        proc = subprocess.run([compiler, "-dumpfullversion"], capture_output=True, text=True,
                              timeout=60)
    except OSError as exc:
        raise ValueError(f"C compiler {compiler!r} not found ({exc}); install gcc and "
                         "gcc-mingw-w64-x86-64") from exc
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


def _build_info(digest: str, compilers: list[str], fmi_version: int) -> dict[str, str]:
    return {"kind": "native", "source_sha256": digest, "compilers": "; ".join(compilers),
            "platforms": " ".join(t[0] for t in _TARGETS[fmi_version]),
            "fmi": f"{fmi_version}.0"}


def native_model_description(model_description: bytes, guid: str, source_files: Sequence[str],
                             build: dict[str, str], fmi_version: int) -> bytes:
    """The native FMU's modelDescription.xml from the pythonfmu one (see the module doc)."""
    root = ET.fromstring(model_description)
    if fmi_version == 2:
        return _pretty(_fmi2_description(root, guid, source_files, build))
    return _pretty(_fmi3_description(root, guid, build))


def _generation_tool() -> str:
    return "it2afstc-fmu fmu_export/native_build.py (C99)"


def _fmi2_description(root: ET.Element, guid: str, source_files: Sequence[str],
                      build: dict[str, str]) -> ET.Element:
    root.set("guid", guid)
    root.set("generationTool", _generation_tool())
    root.attrib.pop("generationDateAndTime", None)
    cs = root.find("CoSimulation")
    cs.set("canNotUseMemoryManagementFunctions", "false")
    cs.set("canGetAndSetFMUstate", "true")
    cs.set("canSerializeFMUstate", "true")
    cs.set("providesDirectionalDerivative", "false")
    for child in list(cs):
        cs.remove(child)
    sf = ET.SubElement(cs, "SourceFiles")
    for f in source_files:
        if f.endswith(".c"):
            ET.SubElement(sf, "File", {"name": f})
    va = root.find("VendorAnnotations")
    if va is None:
        va = ET.Element("VendorAnnotations")
        root.insert(list(root).index(root.find("ModelVariables")), va)
    for tool in list(va):
        va.remove(tool)
    tool = ET.SubElement(va, "Tool", {"name": _VENDOR})
    ET.SubElement(tool, "Build", dict(sorted(build.items())))
    return root


_FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}


def _fmi3_description(md2: ET.Element, token: str, build: dict[str, str]) -> ET.Element:
    attrs = {"fmiVersion": "3.0"}
    for key in ("modelName", "description", "author", "version", "copyright", "license"):
        if md2.get(key) is not None:
            attrs[key] = md2.get(key)
    attrs.update({"instantiationToken": token, "generationTool": _generation_tool(),
                  "variableNamingConvention": md2.get("variableNamingConvention", "structured")})
    root = ET.Element("fmiModelDescription", attrs)
    cs2 = md2.find("CoSimulation")
    ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": cs2.get("modelIdentifier"),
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
    mv = ET.SubElement(root, "ModelVariables")
    n_vars = len(md2.find("ModelVariables"))
    ET.SubElement(mv, "Float64", {"name": "time", "valueReference": str(n_vars),
                                  "causality": "independent", "variability": "continuous",
                                  "description": "simulation time (FMI 3.0's independent "
                                                 "variable; not a variable of the FMI 2.0 FMU)"})
    vrs = []
    for sv in md2.find("ModelVariables"):
        typed = next(c for c in sv if c.tag in _FMI3_TYPE)
        va = {k: sv.get(k) for k in ("name", "valueReference", "description", "causality",
                                     "variability", "initial") if sv.get(k) is not None}
        for k in ("unit", "min", "max"):
            if typed.get(k) is not None:
                va[k] = typed.get(k)
        start = typed.get("start")
        if start is not None and typed.tag != "String":
            va["start"] = start
        el = ET.SubElement(mv, _FMI3_TYPE[typed.tag], va)
        if start is not None and typed.tag == "String":
            ET.SubElement(el, "Start", {"value": start})
        vrs.append(sv.get("valueReference"))
    if vrs != [str(i) for i in range(n_vars)]:
        raise ValueError("the value references of the contract are not 0 .. n-1; the FMI 3.0 "
                         "time variable needs a free one")
    ms = ET.SubElement(root, "ModelStructure")
    ms2 = md2.find("ModelStructure")

    def deps(unknown: ET.Element) -> dict[str, str]:
        out = {"valueReference": vrs[int(unknown.get("index")) - 1]}
        d = unknown.get("dependencies")
        if d is not None:
            out["dependencies"] = " ".join(vrs[int(i) - 1] for i in d.split())
        return out

    for group, tag in (("Outputs", "Output"), ("InitialUnknowns", "InitialUnknown")):
        el = ms2.find(group) if ms2 is not None else None
        for u in el if el is not None else ():
            ET.SubElement(ms, tag, deps(u))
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


def _build_from_contract(name: str, model_description: bytes, out: Path, fmi_version: int,
                         config: dict[str, Any] | None, reference: bool = False) -> Path:
    if fmi_version not in FMI_VERSIONS:
        raise ValueError(f"fmi_version must be one of {FMI_VERSIONS}, got {fmi_version!r}")
    files, digest = native_sources(name, model_description, fmi_version, config, reference)
    guid = "{" + str(uuid.UUID(digest[:32])) + "}"
    entries: dict[str, bytes] = {f"sources/{f}": data for f, data in files.items()}
    compilers = []
    with tempfile.TemporaryDirectory(prefix="native_build_") as td:
        src = Path(td) / "sources"
        src.mkdir()
        for f, data in files.items():
            (src / f).write_bytes(data)
        for platform, compiler, suffix in _TARGETS[fmi_version]:
            compilers.append(_compiler_version(compiler))
            binary = Path(td) / platform / f"{name}{suffix}"
            compile_binary(src, binary, compiler, windows=suffix == ".dll")
            entries[f"binaries/{platform}/{name}{suffix}"] = binary.read_bytes()
    build = _build_info(digest, compilers, fmi_version)
    entries["modelDescription.xml"] = native_model_description(
        model_description, guid, sorted(files), build, fmi_version)
    if fmi_version == 3:
        entries["sources/buildDescription.xml"] = _build_description(name, sorted(files))
    dest = output_path(out, name, fmi_version)
    dest.parent.mkdir(parents=True, exist_ok=True)
    return write_archive(entries, dest)


def build_native_fmu(name: str, out: str | Path, fmi_version: int = 2,
                     config: dict[str, Any] | None = None) -> Path:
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
    """
    _check_name(name)
    if config is None and name not in NATIVE_FMUS:
        raise ValueError(f"unknown native FMU {name!r}; known: {sorted(NATIVE_FMUS)}")
    md = _pythonfmu_descriptions([(name, config)])[name]
    return _build_from_contract(name, md, Path(out), fmi_version, config)


def build_native_all(out: str | Path = "dist", only: Sequence[str] | None = None,
                     fmi_versions: Sequence[int] = (2,)) -> list[Path]:
    """Build the standard native FMUs (all, or ``only``) for each of ``fmi_versions``."""
    names = list(only or NATIVE_FMUS)
    for n in names:
        if n not in NATIVE_FMUS:
            raise ValueError(f"unknown native FMU {n!r}; known: {sorted(NATIVE_FMUS)}")
    for v in fmi_versions:
        if v not in FMI_VERSIONS:
            raise ValueError(f"FMI version must be one of {FMI_VERSIONS}, got {v!r}")
    mds = _pythonfmu_descriptions([(n, None) for n in names])
    return [_build_from_contract(n, mds[n], Path(out), v, None)
            for n in names for v in fmi_versions]


def main_native(out: str, only: Sequence[str] | None, fmi: str, config_file: str | None,
                name: str | None, reference: bool = True) -> list[Path]:
    """``build_fmus.py --native ...``: the FMUs built (ValueError/OSError on bad input).

    With ``config_file``: the controller ``<name>`` and (``reference``, as the pythonfmu
    build) its reference ``<name>Reference`` (signal_reference_model.c), per FMI version."""
    versions = parse_fmi_versions(fmi)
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
        mds = _pythonfmu_descriptions(jobs)
        return [_build_from_contract(n, mds[n], Path(out), v, config, ref)
                for n, _, ref in jobs for v in versions]
    return build_native_all(out, only, versions)


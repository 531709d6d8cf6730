"""System structure: read and write SSP 1.0 system descriptions.

A system is a flat set of FMU components, connections between their variables and parameter
values.  :func:`read_system` reads an ``.ssp`` archive, a folder holding
``SystemStructure.ssd`` or a bare ``.ssd`` file; :func:`write_ssp` writes one (archive or
folder) that validates against the SSP 1.0 schema bundled with fmpy and loads in libcosim.
Knows nothing of the paper: its loop is :mod:`cosim.study.paper_ssp`.

Untrusted input: archives are checked and extracted with :mod:`cosim.engine.safe_archive` (no path
escapes, no links, size limits) and every XML file is parsed without DOCTYPE/entities; the
schema check uses fmpy's ``validate_tree`` on the already-checked document.  fmpy's own
``fmpy.ssp.ssd.read_ssd`` misses connection transformations (it looks for them in the ``ssd``
namespace, the schema puts them in ``ssc``) and the default experiment, and it reads archives
only, so the document is walked here; tests cross-check the result against ``read_ssd``.
"""

from __future__ import annotations

import atexit
import dataclasses
import hashlib
import io
import os
import shutil
import tempfile
import urllib.parse
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

from .safe_archive import (
    ArchiveError,
    UnsafeXMLError,
    check_archive_xml,
    check_xml_file,
    parse_xml,
    safe_extract,
)

__all__ = [
    "SSPError",
    "Connection",
    "System",
    "read_system",
    "write_ssp",
    "validate_ssd_bytes",
    "fmu_parameters",
    "replace_component",
    "NS",
]

NS = {
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
    "ssb": "http://ssp-standard.org/SSP1/SystemStructureSignalDictionary",
}
_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")


class SSPError(Exception):
    """A system description cannot be read, is invalid, or uses an unsupported feature."""


@dataclass
class Connection:
    """One connection ``start_element.start_connector -> end_element.end_connector``.

    ``factor``/``offset`` hold an SSP ``LinearTransformation`` (value = factor * x + offset).
    """

    start_element: str
    start_connector: str
    end_element: str
    end_connector: str
    factor: float = 1.0
    offset: float = 0.0

    @property
    def start(self) -> str:
        """``"Element.connector"`` of the source."""
        return f"{self.start_element}.{self.start_connector}"

    @property
    def end(self) -> str:
        """``"Element.connector"`` of the destination."""
        return f"{self.end_element}.{self.end_connector}"


@dataclass
class System:
    """A flat co-simulation system.

    Attributes
    ----------
    name : str
        System name.
    components : dict of str to Path
        Component name -> FMU file (absolute), in declaration order.
    connections : list of Connection
        Variable connections.
    parameters : dict of str to object
        ``"Component.variable"`` -> value (float, int, bool or str), bindings applied with SSP
        precedence (system level over component level, later bindings over earlier ones).
    start_time, stop_time : float or None
        ``DefaultExperiment`` of the SSD (start 0 when absent).
    source : Path or None
        File or folder the system was read from.
    connector_types : dict of str to str
        ``"Component.connector"`` -> declared SSP type (Real, Integer, ...), where declared.
    """

    name: str
    components: dict[str, Path]
    connections: list[Connection] = field(default_factory=list)
    parameters: dict[str, Any] = field(default_factory=dict)
    start_time: float = 0.0
    stop_time: float | None = None
    source: Path | None = None
    connector_types: dict[str, str] = field(default_factory=dict)


# --------------------------------------------------------------------------------------------
# reading

_EXTRACTED: dict[tuple[str, int, int], Path] = {}
_TMP_ROOT: list[Path] = []


def _tmp_root() -> Path:
    if not _TMP_ROOT:
        d = Path(tempfile.mkdtemp(prefix="cosim-ssp-"))
        _TMP_ROOT.append(d)
        atexit.register(shutil.rmtree, d, True)
    return _TMP_ROOT[0]


def _extract_ssp(path: Path) -> Path:
    st = path.stat()
    key = (str(path.resolve()), st.st_size, st.st_mtime_ns)
    hit = _EXTRACTED.get(key)
    if hit is not None and hit.is_dir():
        return hit
    try:
        check_archive_xml(path)
        digest = hashlib.sha256(key[0].encode()).hexdigest()[:16]
        target = _tmp_root() / f"{path.stem}-{digest}-{st.st_mtime_ns}"
        if target.exists():
            shutil.rmtree(target)
        safe_extract(path, target)
    except (ArchiveError, UnsafeXMLError) as e:
        raise SSPError(str(e)) from None
    _EXTRACTED[key] = target
    return target


def validate_ssd_bytes(data: bytes, schema: str = "SystemStructureDescription.xsd") -> None:
    """Validate an (already safety-checked) SSP document against fmpy's bundled schema.

    Raises
    ------
    SSPError
        With the schema errors (line, column, message).
    """
    from fmpy.ssp.ssd import validate_tree
    from lxml import etree

    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False)
    try:
        root = etree.fromstring(data, parser=parser)
        validate_tree(root, schema)
    except etree.XMLSyntaxError as e:
        raise SSPError(f"malformed XML: {e}") from None
    except Exception as e:  # fmpy raises a plain Exception with the schema messages
        raise SSPError(str(e).replace("SystemStructure.ssd", schema)) from None


def _typed_value(el: ET.Element, where: str) -> Any:
    for t in _TYPES:
        v = el.find(f"ssv:{t}", NS)
        if v is None:
            continue
        raw = v.get("value")
        if raw is None:
            raise SSPError(f"{where}: {t} value missing")
        try:
            if t == "Real":
                return float(raw)
            if t == "Integer":
                return int(raw)
            if t == "Boolean":
                if raw.strip() in ("true", "1"):
                    return True
                if raw.strip() in ("false", "0"):
                    return False
                raise ValueError(raw)
            if t == "String":
                return raw
        except ValueError:
            raise SSPError(f"{where}: invalid {t} value {raw!r}") from None
        raise SSPError(f"{where}: {t} parameters are not supported")
    raise SSPError(f"{where}: parameter without a value element")


def _resolve_uri(root: Path, uri: str, where: str, contained: bool) -> Path:
    parsed = urllib.parse.urlparse(uri)
    if parsed.scheme in ("", "file"):
        p = urllib.parse.unquote(parsed.path if parsed.scheme == "file" else uri)
    elif len(parsed.scheme) == 1:  # a Windows drive letter
        p = uri
    else:
        raise SSPError(f"{where}: unsupported URI scheme {parsed.scheme!r} in {uri!r}")
    path = Path(p)
    if not path.is_absolute():
        path = root / path
    path = path.resolve()
    if contained and root.resolve() not in path.parents:
        raise SSPError(f"{where}: {uri!r} points outside the SSP archive")
    return path


def _read_parameter_set(ps: ET.Element, where: str) -> list[tuple[str, Any]]:
    out = []
    for p in ps.findall("ssv:Parameters/ssv:Parameter", NS):
        name = p.get("name")
        if not name:
            raise SSPError(f"{where}: parameter without a name")
        out.append((name, _typed_value(p, f"{where}: parameter {name!r}")))
    return out


def _read_bindings(
    el: ET.Element, root: Path, where: str, contained: bool
) -> list[tuple[str, Any]]:
    values: list[tuple[str, Any]] = []
    for b in el.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        btype = b.get("type", "application/x-ssp-parameter-set")
        if btype != "application/x-ssp-parameter-set":
            raise SSPError(f"{where}: parameter binding type {btype!r} is not supported")
        if b.find("ssd:ParameterMapping", NS) is not None:
            raise SSPError(f"{where}: ParameterMapping is not supported")
        prefix = b.get("prefix", "") or ""
        src = b.get("source")
        sets: list[tuple[ET.Element, str]] = []
        if src:
            path = _resolve_uri(root, src, where, contained)
            if not path.is_file():
                raise SSPError(f"{where}: parameter file {src!r} not found")
            try:
                data = check_xml_file(path)
            except UnsafeXMLError as e:
                raise SSPError(str(e)) from None
            validate_ssd_bytes(data, "SystemStructureParameterValues.xsd")
            sets.append((parse_xml(data, str(path)), f"{where} ({src})"))
        for ps in b.findall("ssd:ParameterValues/ssv:ParameterSet", NS):
            sets.append((ps, where))
        for ps, w in sets:
            values.extend((prefix + n, v) for n, v in _read_parameter_set(ps, w))
    return values


def read_system(path: str | os.PathLike, validate: bool = True) -> System:
    """Read an SSP 1.0 system.

    Parameters
    ----------
    path : path-like
        An ``.ssp`` archive (checked and extracted safely, once per process and file version),
        a folder holding ``SystemStructure.ssd``, or an ``.ssd`` file (FMU sources relative to
        its folder).
    validate : bool
        Validate the SSD (and referenced ``.ssv`` files) against the SSP 1.0 schema.

    Returns
    -------
    System

    Raises
    ------
    SSPError
        Missing files, unsafe archive or XML, schema violations, unknown elements in
        connections or parameters, unsupported features (nested systems, parameter mappings,
        signal dictionaries).
    """
    p = Path(path)
    if not p.exists():
        raise SSPError(f"{p}: no such file or folder")
    contained = False
    if p.is_dir():
        root, ssd = p, p / "SystemStructure.ssd"
    elif p.suffix.lower() == ".ssd":
        root, ssd = p.parent, p
    else:
        root = _extract_ssp(p)
        ssd = root / "SystemStructure.ssd"
        contained = True
    if not ssd.is_file():
        raise SSPError(f"{p}: SystemStructure.ssd not found")
    try:
        data = check_xml_file(ssd)
        doc = parse_xml(data, str(ssd))
    except UnsafeXMLError as e:
        raise SSPError(str(e)) from None
    if validate:
        validate_ssd_bytes(data)
    if doc.tag != f"{{{NS['ssd']}}}SystemStructureDescription":
        raise SSPError(f"{ssd}: root element is not ssd:SystemStructureDescription")
    sysel = doc.find("ssd:System", NS)
    if sysel is None:
        raise SSPError(f"{ssd}: no System element")
    sname = sysel.get("name", "system")
    if sysel.find("ssd:SignalDictionaries", NS) is not None:
        raise SSPError(f"system {sname!r}: signal dictionaries are not supported")

    components: dict[str, Path] = {}
    comp_params: list[tuple[str, Any]] = []
    connector_types: dict[str, str] = {}
    connector_kinds: dict[str, str] = {}
    elements = sysel.find("ssd:Elements", NS)
    for el in list(elements) if elements is not None else []:
        tag = el.tag.split("}")[-1]
        name = el.get("name", "")
        if tag == "System":
            raise SSPError(f"nested system {name!r}: only flat systems are supported")
        if tag != "Component":
            raise SSPError(f"element {name!r}: {tag} is not supported")
        ctype = el.get("type", "application/x-fmu-sharedlibrary")
        if ctype != "application/x-fmu-sharedlibrary":
            raise SSPError(f"component {name!r}: type {ctype!r} is not supported (FMUs only)")
        if name in components:
            raise SSPError(f"component {name!r} is declared twice")
        src = el.get("source")
        if not src:
            raise SSPError(f"component {name!r}: no source")
        fmu = _resolve_uri(root, src, f"component {name!r}", contained)
        if not fmu.is_file():
            raise SSPError(f"component {name!r}: FMU {src!r} not found ({fmu})")
        components[name] = fmu
        for c in el.findall("ssd:Connectors/ssd:Connector", NS):
            key = f"{name}.{c.get('name')}"
            connector_kinds[key] = c.get("kind", "")
            for t in _TYPES:
                if c.find(f"ssc:{t}", NS) is not None:
                    connector_types[key] = t
        comp_params.extend(
            (f"{name}.{n}", v)
            for n, v in _read_bindings(el, root, f"component {name!r}", contained)
        )

    parameters: dict[str, Any] = dict(comp_params)
    for n, v in _read_bindings(sysel, root, f"system {sname!r}", contained):
        comp = n.split(".", 1)[0]
        if "." not in n or comp not in components:
            raise SSPError(f"system {sname!r}: parameter {n!r} names no component")
        parameters[n] = v  # system level takes precedence

    connections: list[Connection] = []
    for c in sysel.findall("ssd:Connections/ssd:Connection", NS):
        se, sc = c.get("startElement"), c.get("startConnector")
        ee, ec = c.get("endElement"), c.get("endConnector")
        label = f"connection {se}.{sc} -> {ee}.{ec}"
        if not se or not ee:
            raise SSPError(f"{label}: connections to system connectors are not supported")
        for e in (se, ee):
            if e not in components:
                raise SSPError(f"{label}: unknown element {e!r}")
        factor, offset = 1.0, 0.0
        lt = c.find("ssc:LinearTransformation", NS)
        if lt is None:
            lt = c.find("ssd:LinearTransformation", NS)
        if lt is not None:
            try:
                factor = float(lt.get("factor", "1"))
                offset = float(lt.get("offset", "0"))
            except ValueError:
                raise SSPError(f"{label}: invalid LinearTransformation") from None
        for t in ("BooleanMappingTransformation", "IntegerMappingTransformation",
                  "EnumerationMappingTransformation"):
            if c.find(f"ssc:{t}", NS) is not None:
                raise SSPError(f"{label}: {t} is not supported")
        connections.append(Connection(se, sc, ee, ec, factor, offset))

    start, stop = 0.0, None
    de = doc.find("ssd:DefaultExperiment", NS)
    if de is not None:
        start = float(de.get("startTime", "0"))
        if de.get("stopTime") is not None:
            stop = float(de.get("stopTime"))
    return System(
        name=sname,
        components=components,
        connections=connections,
        parameters=parameters,
        start_time=start,
        stop_time=stop,
        source=p,
        connector_types=connector_types,
    )


# --------------------------------------------------------------------------------------------
# writing

def _ssv_value(parent: ET.Element, value: Any, vtype: str | None) -> None:
    if vtype is None:
        if isinstance(value, bool):
            vtype = "Boolean"
        elif isinstance(value, int):
            vtype = "Integer"
        elif isinstance(value, float):
            vtype = "Real"
        else:
            vtype = "String"
    if vtype == "Boolean":
        text = "true" if value else "false"
    elif vtype == "Integer":
        text = str(int(value))
    elif vtype == "Real":
        text = repr(float(value))
    else:
        text = str(value)
    ET.SubElement(parent, f"{{{NS['ssv']}}}{vtype}", {"value": text})


def _model_description_root(fmu: Path) -> ET.Element:
    from .safe_archive import check_archive

    infos = check_archive(fmu)
    names = {i.filename for i in infos}
    if "modelDescription.xml" not in names:
        raise SSPError(f"{fmu}: no modelDescription.xml")
    with zipfile.ZipFile(fmu) as zf:
        data = zf.read("modelDescription.xml")
    return parse_xml(data, f"{fmu}!modelDescription.xml")


#: FMI 3.0 variable elements and the SSP 1.0 type each maps to (SSP 1.0 knows the FMI 2.0
#: types: an FMI 3.0 Float64 is an ssc:Real connector, an Int32 an ssc:Integer)
FMI3_SSP_TYPES = {"Float64": "Real", "Float32": "Real", "Int8": "Integer", "UInt8": "Integer",
                  "Int16": "Integer", "UInt16": "Integer", "Int32": "Integer",
                  "UInt32": "Integer", "Int64": "Integer", "UInt64": "Integer",
                  "Boolean": "Boolean", "String": "String", "Enumeration": "Enumeration",
                  "Binary": "Binary"}


def _variable_elements(root: ET.Element) -> list[tuple[ET.Element, ET.Element | None, str]]:
    """``(variable element, typed element, SSP type)`` of an FMI 2.0 (``ScalarVariable``
    with a type child) or FMI 3.0 (a typed element under ``ModelVariables``) description."""
    out: list[tuple[ET.Element, ET.Element | None, str]] = []
    if str(root.get("fmiVersion", "2.0")).startswith("3."):
        mv = root.find("ModelVariables")
        for el in (list(mv) if mv is not None else []):
            if el.tag in FMI3_SSP_TYPES:
                out.append((el, el, FMI3_SSP_TYPES[el.tag]))
        return out
    for sv in root.iter("ScalarVariable"):
        el = next((c for c in sv if c.tag in _TYPES), None)
        out.append((sv, el, el.tag if el is not None else "Real"))
    return out


def _fmu_variables(fmu: Path) -> dict[str, tuple[str, str]]:
    """name -> (SSP type, causality) from an FMU's modelDescription (read safely; FMI 2.0
    or 3.0)."""
    out = {}
    for sv, _, t in _variable_elements(_model_description_root(fmu)):
        out[sv.get("name", "")] = (t, sv.get("causality", "local"))
    return out


def fmu_parameters(fmu: str | os.PathLike) -> dict[str, tuple[str, Any]]:
    """Parameters of an FMU with their start values: name -> (SSP type, start).

    Reads ``modelDescription.xml`` safely (FMI 2.0 or 3.0); the start is converted to its
    type (Real: float, Integer: int, Boolean: bool, String: str; an FMI 3.0 String's start is
    its ``<Start value>`` child), and variables without a start are left out, as are FMI 3.0
    arrays (several start values: SSP 1.0 parameters are scalars).
    """
    out: dict[str, tuple[str, Any]] = {}
    for sv, el, t in _variable_elements(_model_description_root(Path(fmu))):
        if sv.get("causality") != "parameter" or el is None:
            continue
        if el.find("Dimension") is not None:
            continue
        raw = el.get("start")
        if raw is None and t == "String":
            start = el.find("Start")
            raw = start.get("value") if start is not None else None
        if raw is None:
            continue
        if t == "Real":
            value: Any = float(raw)
        elif t in ("Integer", "Enumeration"):
            value = int(raw)
        elif t == "Boolean":
            value = raw.strip() in ("true", "1")
        else:
            value = raw
        out[sv.get("name", "")] = (t, value)
    return out


def replace_component(system: System, component: str, fmu: str | os.PathLike
                      ) -> tuple[System, list[str]]:
    """A copy of ``system`` whose ``component`` runs the FMU ``fmu`` instead (e.g. another
    controller in the same loop).

    The connections stay; each must name a variable of the new FMU with a compatible
    causality (an input stays an input, an output an output). The system's parameter bindings
    of ``component`` are kept where the new FMU declares that variable as settable and
    dropped otherwise (an FSTC has no ``gamma_a``): the names dropped are returned.

    Raises
    ------
    SSPError
        An unknown component, a missing FMU, or a connection the new FMU cannot serve
        (naming the connector).
    """
    if component not in system.components:
        raise SSPError(f"system {system.name!r} has no component {component!r} (components: "
                       f"{', '.join(system.components) or 'none'})")
    path = Path(fmu).resolve()
    if not path.is_file():
        raise SSPError(f"component {component}: FMU {path} not found")
    try:
        variables = _fmu_variables(path)
    except (ArchiveError, UnsafeXMLError, OSError, KeyError, zipfile.BadZipFile) as e:
        raise SSPError(f"component {component}: {path.name}: cannot read its "
                       f"modelDescription.xml ({e})") from None
    for c in system.connections:
        for elem, conn, want in ((c.start_element, c.start_connector, "output"),
                                 (c.end_element, c.end_connector, "input")):
            if elem != component:
                continue
            if conn not in variables:
                raise SSPError(f"component {component}: {path.name} has no variable "
                               f"{conn!r} (connection {c.start} -> {c.end})")
            causality = variables[conn][1]
            if causality != want:
                raise SSPError(f"component {component}: {path.name}'s {conn!r} is "
                               f"{causality}, the connection {c.start} -> {c.end} needs "
                               f"an {want}")
    kept: dict[str, Any] = {}
    dropped: list[str] = []
    prefix = f"{component}."
    for name, value in system.parameters.items():
        var = name[len(prefix):] if name.startswith(prefix) else None
        if var is not None and (var not in variables or variables[var][1] in
                                ("output", "calculatedParameter", "independent")):
            dropped.append(name)
        else:
            kept[name] = value
    components = {k: (path if k == component else v) for k, v in system.components.items()}
    types = {k: v for k, v in system.connector_types.items()
             if not k.startswith(prefix) or k[len(prefix):] in variables}
    new = dataclasses.replace(system, components=components, parameters=kept,
                              connections=list(system.connections), connector_types=types)
    return new, dropped


def _parameter_set(parent: ET.Element, set_name: str, items: list[tuple[str, Any]],
                   types: list[str]) -> ET.Element:
    """Append ``ssd:ParameterBindings`` with one inline parameter set to ``parent``."""
    d = NS["ssd"]
    pbs = ET.SubElement(parent, f"{{{d}}}ParameterBindings")
    pb = ET.SubElement(pbs, f"{{{d}}}ParameterBinding")
    pv = ET.SubElement(pb, f"{{{d}}}ParameterValues")
    ps = ET.SubElement(pv, f"{{{NS['ssv']}}}ParameterSet", {"version": "1.0", "name": set_name})
    plist = ET.SubElement(ps, f"{{{NS['ssv']}}}Parameters")
    for (pname, value), vtype in zip(items, types, strict=True):
        pe = ET.SubElement(plist, f"{{{NS['ssv']}}}Parameter", {"name": pname})
        _ssv_value(pe, value, vtype)
    return pbs


def write_ssp(
    path: str | os.PathLike,
    system: System,
    parameter_types: Mapping[str, str] | None = None,
    validate: bool = True,
    parameter_level: str = "component",
    parameter_set: str | None = None,
) -> Path:
    """Write a system as SSP 1.0: an ``.ssp`` archive, or a folder when ``path`` has no
    ``.ssp`` suffix.

    The FMUs are copied to ``resources/<Component>.fmu``; each component declares connectors
    (kind and type from its modelDescription) for the variables used in connections; parameter
    values are written inline (``ssd:ParameterValues``, types from the modelDescription unless
    ``parameter_types`` says otherwise); ``DefaultExperiment`` carries the start and stop time.

    ``parameter_level="component"`` (default) writes one set per component with plain names;
    ``"system"`` puts all values into one system-level set with component-qualified names
    (``Arm.coriolis_paper``), which this master reads but libcosim and ecos ignore (measured:
    libcosimpy 0.0.x and ecospy 0.7.2 ran such a file with the FMUs' defaults). For a file
    every host applies, write per-component sets that share one name (``parameter_set``):
    libcosim applies component sets, ecos applies the set of the name it is given to every
    component, this master and ``fmpy.ssp`` read component sets.

    Parameters
    ----------
    path : path-like
        Destination ``.ssp`` file or folder.
    system : System
        What to write (``components`` must point at existing FMU files).
    parameter_types : mapping, optional
        ``"Comp.var"`` -> SSP type for parameters, overriding the modelDescription.
    validate : bool
        Validate the written SSD against fmpy's bundled SSP 1.0 schema.
    parameter_level : {"system", "component"}
        Where the parameter values go (see above).
    parameter_set : str, optional
        Name of the parameter set(s) (default ``<Component>-parameters`` per component,
        ``<System>-parameters`` at system level); one name for every component's set lets a
        host that applies one named set to the whole system (ecos) apply all of them.

    Returns
    -------
    Path
        The written file or folder.
    """
    if parameter_level not in ("system", "component"):
        raise SSPError(f"parameter_level {parameter_level!r}: use 'system' or 'component'")
    for prefix, uri in NS.items():
        if prefix in ("ssc", "ssd", "ssv"):
            ET.register_namespace(prefix, uri)
    ptypes = dict(parameter_types or {})
    variables = {n: _fmu_variables(Path(f)) for n, f in system.components.items()}
    used: dict[str, dict[str, str]] = {n: {} for n in system.components}
    for c in system.connections:
        for el, con, kind in ((c.start_element, c.start_connector, "output"),
                              (c.end_element, c.end_connector, "input")):
            if el not in variables:
                raise SSPError(f"connection {c.start} -> {c.end}: unknown element {el!r}")
            if con not in variables[el]:
                raise SSPError(f"connection {c.start} -> {c.end}: {el} has no variable {con!r}")
            used[el][con] = kind

    d = NS["ssd"]
    root = ET.Element(f"{{{d}}}SystemStructureDescription", {"version": "1.0",
                                                             "name": system.name})
    sysel = ET.SubElement(root, f"{{{d}}}System", {"name": system.name})
    elements = ET.SubElement(sysel, f"{{{d}}}Elements")
    for name in system.components:
        comp = ET.SubElement(elements, f"{{{d}}}Component", {
            "name": name, "type": "application/x-fmu-sharedlibrary",
            "source": f"resources/{name}.fmu"})
        if used[name]:
            cons = ET.SubElement(comp, f"{{{d}}}Connectors")
            for con, kind in used[name].items():
                vtype = variables[name][con][0]
                ce = ET.SubElement(cons, f"{{{d}}}Connector", {"name": con, "kind": kind})
                ET.SubElement(ce, f"{{{NS['ssc']}}}{vtype}")
        for k in system.parameters:
            cname, _, var = k.partition(".")
            if cname not in system.components:
                raise SSPError(f"parameter {k!r} names no component")
            if var not in variables[cname]:
                raise SSPError(f"parameter {k}: {cname} has no variable {var!r}")
        if parameter_level == "component":
            own = [(k.split(".", 1)[1], v) for k, v in system.parameters.items()
                   if k.split(".", 1)[0] == name]
            if own:
                _parameter_set(comp, parameter_set or f"{name}-parameters", own,
                               [ptypes.get(f"{name}.{var}", variables[name][var][0])
                                for var, _ in own])
    if parameter_level == "system" and system.parameters:
        items = list(system.parameters.items())
        pbs = _parameter_set(sysel, parameter_set or f"{system.name}-parameters", items,
                             [ptypes.get(k, variables[k.split(".", 1)[0]][k.split(".", 1)[1]][0])
                              for k, _ in items])
        sysel.remove(pbs)
        sysel.insert(0, pbs)  # the schema puts a system's bindings before its Elements
    if system.connections:
        conns = ET.SubElement(sysel, f"{{{d}}}Connections")
        for c in system.connections:
            ce = ET.SubElement(conns, f"{{{d}}}Connection", {
                "startElement": c.start_element, "startConnector": c.start_connector,
                "endElement": c.end_element, "endConnector": c.end_connector})
            if c.factor != 1.0 or c.offset != 0.0:
                ET.SubElement(ce, f"{{{NS['ssc']}}}LinearTransformation",
                              {"factor": repr(float(c.factor)), "offset": repr(float(c.offset))})
    attrs = {"startTime": repr(float(system.start_time))}
    if system.stop_time is not None:
        attrs["stopTime"] = repr(float(system.stop_time))
    ET.SubElement(root, f"{{{d}}}DefaultExperiment", attrs)
    ET.indent(root)
    data = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
    if validate:
        validate_ssd_bytes(data)

    out = Path(path)
    if out.suffix.lower() == ".ssp":
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_name(out.name + ".tmp")
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("SystemStructure.ssd", data)
            for name, fmu in system.components.items():
                zf.write(fmu, f"resources/{name}.fmu")
        os.replace(tmp, out)
    else:
        (out / "resources").mkdir(parents=True, exist_ok=True)
        (out / "SystemStructure.ssd").write_bytes(data)
        for name, fmu in system.components.items():
            dest = out / "resources" / f"{name}.fmu"
            if Path(fmu).resolve() != dest.resolve():
                shutil.copyfile(fmu, dest)
    return out


def _zip_folder_xml(folder: Path) -> io.BytesIO:  # pragma: no cover - helper for fmpy checks
    """An in-memory archive of a folder's SSD/SSV files (for ``fmpy.ssp.ssd.read_ssd``)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for f in folder.rglob("*"):
            if f.is_file() and not f.is_symlink() and f.suffix in (".ssd", ".ssv", ".ssm"):
                zf.write(f, f.relative_to(folder).as_posix())
    buf.seek(0)
    return buf

"""The model description of a project FMU, rendered from its variable table (FMI 2.0).

Owns the declarative variable table (:class:`Var`: type, causality, variability, initial,
unit, min/max, output dependencies, inert), the unit table (:data:`UNIT_DEFINITIONS`), the one
formatting of reals (:func:`format_real`), what every FMU states (author, license, version,
log categories) and :func:`render_model_description`, which writes a complete, deterministic
``modelDescription.xml`` element (UnitDefinitions, LogCategories, DefaultExperiment,
VendorAnnotations with the build record, ModelVariables, ModelStructure Outputs and
InitialUnknowns with dependencies). Pure Python: no pythonfmu, no model code, so both kinds
(the pythonfmu slaves, the native FMUs' generator) share one rendering of a declaration
(:mod:`fmu_export.declaration`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any
from xml.etree.ElementTree import Element, SubElement

__all__ = ["AUTHOR", "LICENSE", "LOG_CATEGORIES", "UNIT_DEFINITIONS", "VERSION", "Var",
           "format_real", "format_value", "render_model_description"]

#: SI base-unit exponents of the units the slaves use (FMI 2.0 ``<BaseUnit>`` attributes).
UNIT_DEFINITIONS: dict[str, dict[str, int]] = {
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "s": {"s": 1},
    "1/s": {"s": -1},
    "kg": {"kg": 1},
    "m": {"m": 1},
    "m/s2": {"m": 1, "s": -2},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    # learning rates, learned gains and singular values: their physical units depend on the
    # plant (b_i's would need a fractional exponent), so they are declared dimensionless
    "1": {},
}

_TYPES = ("Real", "Integer", "Boolean", "String")

#: The author, license and model version every project FMU states (both kinds).
AUTHOR = "it2afstc-fmu contributors"
LICENSE = "MIT"
VERSION = "0.1.0"

#: The log categories of every project FMU (both kinds).
LOG_CATEGORIES: dict[str, str] = {
    "logStatusWarning": "Log messages with fmi2Warning status.",
    "logStatusDiscard": "Log messages with fmi2Discard status.",
    "logStatusError": "Log messages with fmi2Error status.",
    "logStatusFatal": "Log messages with fmi2Fatal status.",
    "logAll": "Log all messages.",
}


def format_real(value: float) -> str:
    """A real as the model descriptions and the C tables write it: the shortest text that
    reads back as the same double (``repr``)."""
    return repr(float(value))


@dataclass
class Var:
    """One FMI scalar variable of a slave.

    Parameters
    ----------
    name : str
        Structured FMI name, e.g. ``"q[1]"`` or ``"gamma_g[1,2]"``.
    type : {"Real", "Integer", "Boolean", "String"}
    causality : {"input", "output", "parameter", "local"}
    start : float, int, bool or str
        Start value (the default value of parameters and inputs; the value of outputs with
        ``initial="exact"``). Ignored in the XML when ``initial == "calculated"``.
    variability : str, optional
        Default: ``continuous`` for Real inputs/outputs, ``discrete`` for other inputs/outputs,
        ``fixed`` for parameters.
    initial : {"exact", "calculated"}, optional
        Only for outputs; default ``"exact"``.
    unit, description : str, optional
    min, max : float, optional
        Declared range (the slave still validates at initialization).
    depends : sequence of str, optional
        For outputs: the inputs the output depends on directly (FMI ``dependencies``); the
        empty default means no direct feedthrough (the output changes only in doStep).
    init_depends : sequence of str, optional
        For calculated outputs: the parameters they are computed from at initialization.
    inert : bool, optional
        The parameter has no effect in this configuration (a change is refused or logged).
    """

    name: str
    type: str
    causality: str
    start: Any = None
    variability: str | None = None
    initial: str | None = None
    unit: str | None = None
    description: str | None = None
    min: float | None = None
    max: float | None = None
    depends: Sequence[str] = ()
    init_depends: Sequence[str] | None = None
    inert: bool = False

    def __post_init__(self) -> None:
        if self.type not in _TYPES:
            raise ValueError(f"Var {self.name}: type must be one of {_TYPES}, got {self.type!r}")
        if self.causality not in ("input", "output", "parameter", "local"):
            raise ValueError(f"Var {self.name}: bad causality {self.causality!r}")
        if self.variability is None:
            if self.causality == "parameter":
                self.variability = "fixed"
            elif self.type == "Real":
                self.variability = "continuous"
            else:
                self.variability = "discrete"
        if self.type != "Real" and self.variability == "continuous":
            raise ValueError(f"Var {self.name}: only Real variables can be continuous")
        if self.causality == "output" and self.initial is None:
            self.initial = "exact"
        if self.unit is not None and not (isinstance(self.unit, str) and self.unit):
            raise ValueError(f"Var {self.name}: unit must be a non-empty string, got "
                             f"{self.unit!r}")

    def coerce(self, value: Any) -> Any:
        """Convert a value coming from the host to this variable's Python type (never raises)."""
        try:
            if self.type == "Real":
                return float(value)
            if self.type == "Integer":
                return int(value)
            if self.type == "Boolean":
                return bool(value)
            return str(value)
        except Exception:  # noqa: BLE001 - a setter must never raise
            return float("nan") if self.type == "Real" else value


def format_value(value: Any, type_: str) -> str:
    """Render a start/min/max value for the XML (reals by :func:`format_real`)."""
    if type_ == "Real":
        return format_real(value)
    if type_ == "Integer":
        return str(int(value))
    if type_ == "Boolean":
        return "true" if value else "false"
    return str(value)


def render_model_description(
    specs: Sequence[Var], *, model_name: str, guid: str, description: str, author: str,
    version: str, license: str, generation_tool: str, cosim_options: Mapping[str, Any],
    log_categories: Mapping[str, str], experiment: tuple[float, float, float],
    build: Mapping[str, Any], units: Mapping[str, Mapping[str, int]] | None = None,
) -> Element:
    """Complete, deterministic ``fmiModelDescription`` element (no timestamp, GUID given).

    Parameters
    ----------
    specs : sequence of Var
        The variables, in value-reference order (value reference = position).
    model_name, guid, description, author, version, license, generation_tool : str
        Attributes of the root element (``model_name`` is also the model identifier).
    cosim_options : mapping
        ``<CoSimulation>`` capability flags (rendered lower-case).
    log_categories : mapping
        Category name -> description.
    experiment : (start, stop, step)
        The ``<DefaultExperiment>``.
    build : mapping
        The build record, rendered into ``VendorAnnotations/Tool[@name='it2afstc-fmu']/Build``.
    units : mapping, optional
        Unit definitions beyond :data:`UNIT_DEFINITIONS` (a TOML's ``[fmu.units]``).
    """
    table = {**UNIT_DEFINITIONS, **(units or {})}
    attrib = {
        "fmiVersion": "2.0",
        "modelName": model_name,
        "guid": guid,
        "description": description,
        "author": author,
        "version": version,
        "license": license,
        "generationTool": generation_tool,
        "variableNamingConvention": "structured",
        "numberOfEventIndicators": "0",
    }
    root = Element("fmiModelDescription", attrib)
    cs = {"modelIdentifier": model_name}
    for key, value in cosim_options.items():
        cs[key] = str(value).lower()
    cs["canNotUseMemoryManagementFunctions"] = "true"
    SubElement(root, "CoSimulation", cs)

    units = sorted({s.unit for s in specs if s.unit})
    if units:
        ud = SubElement(root, "UnitDefinitions")
        for u in units:
            ue = SubElement(ud, "Unit", {"name": u})
            SubElement(ue, "BaseUnit", {k: str(e) for k, e in table[u].items()})

    cats = SubElement(root, "LogCategories")
    for cat, desc in log_categories.items():
        SubElement(cats, "Category", {"name": cat, "description": desc})

    t0, t1, dt = experiment
    SubElement(root, "DefaultExperiment",
               {"startTime": format_real(t0), "stopTime": format_real(t1),
                "stepSize": format_real(dt)})

    va = SubElement(root, "VendorAnnotations")
    tool = SubElement(va, "Tool", {"name": "it2afstc-fmu"})
    SubElement(tool, "Build", {k: str(v) for k, v in sorted(build.items())})

    mv = SubElement(root, "ModelVariables")
    index = {}
    for i, s in enumerate(specs):
        index[s.name] = i + 1
        sv_attrib = {"name": s.name, "valueReference": str(i)}
        if s.description:
            sv_attrib["description"] = s.description
        sv_attrib["causality"] = s.causality
        sv_attrib["variability"] = s.variability
        if s.causality == "output":
            sv_attrib["initial"] = s.initial
        sv = SubElement(mv, "ScalarVariable", sv_attrib)
        t_attrib = {}
        if s.unit:
            t_attrib["unit"] = s.unit
        if s.min is not None:
            t_attrib["min"] = format_value(s.min, s.type)
        if s.max is not None:
            t_attrib["max"] = format_value(s.max, s.type)
        if s.start is not None and not (s.causality == "output" and s.initial == "calculated"):
            t_attrib["start"] = format_value(s.start, s.type)
        SubElement(sv, s.type, t_attrib)

    ms = SubElement(root, "ModelStructure")
    outs = [s for s in specs if s.causality == "output"]
    if outs:
        oe = SubElement(ms, "Outputs")
        for s in outs:
            SubElement(oe, "Unknown", {
                "index": str(index[s.name]),
                "dependencies": " ".join(str(index[d]) for d in s.depends),
            })
    calc = [s for s in outs if s.initial == "calculated"]
    if calc:
        ie = SubElement(ms, "InitialUnknowns")
        for s in calc:
            a = {"index": str(index[s.name])}
            if s.init_depends is not None:
                a["dependencies"] = " ".join(str(index[d]) for d in s.init_depends)
            SubElement(ie, "Unknown", a)
    return root

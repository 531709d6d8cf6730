"""The semantic content of a model description (FMI 2.0 or 3.0), for comparing renderings.

:func:`contract` reads what a host depends on: per variable (in value-reference order) its
name, value reference, type, causality, variability, initial, unit, start, min, max and
description; the DefaultExperiment; the ModelStructure (outputs and initial unknowns with
their dependencies, as value references); the unit definitions. Attribute order, whitespace,
GUIDs and build annotations do not count. ``python tests/_md_contract.py DIR OUT.json``
records the contracts of every FMU under DIR (how ``tests/data/md_contracts.json`` was made,
from the FMUs the code before the declarations built).
"""

from __future__ import annotations

import json
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

__all__ = ["contract", "contracts_of"]

_TYPES2 = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean", "String": "String"}
_TYPES3 = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean", "String": "String"}


def _start(type_: str, raw: str | None):
    if raw is None:
        return None
    if type_ == "Real":
        return float(raw)
    if type_ == "Integer":
        return int(raw)
    if type_ == "Boolean":
        return raw in ("true", "1")
    return raw


def _number(type_: str, raw: str | None):
    return None if raw is None else (float(raw) if type_ == "Real" else int(raw))


def contract(xml: bytes | str) -> dict:
    """The semantic content of one model description (see the module docstring)."""
    root = ET.fromstring(xml)
    fmi3 = root.get("fmiVersion", "").startswith("3")
    variables = []
    if fmi3:
        for el in root.find("ModelVariables"):
            if el.get("causality") == "independent":
                continue
            t = _TYPES3[el.tag]
            start = el.get("start")
            if t == "String" and el.find("Start") is not None:
                start = el.find("Start").get("value")
            variables.append({"name": el.get("name"), "vr": int(el.get("valueReference")),
                              "type": t, "causality": el.get("causality", "local"),
                              "variability": el.get("variability"),
                              "initial": el.get("initial"), "unit": el.get("unit"),
                              "start": _start(t, start), "min": _number(t, el.get("min")),
                              "max": _number(t, el.get("max")),
                              "description": el.get("description")})
    else:
        for sv in root.iter("ScalarVariable"):
            typed = next(c for c in sv if c.tag in _TYPES2)
            t = typed.tag
            variables.append({"name": sv.get("name"), "vr": int(sv.get("valueReference")),
                              "type": t, "causality": sv.get("causality", "local"),
                              "variability": sv.get("variability"),
                              "initial": sv.get("initial"), "unit": typed.get("unit"),
                              "start": _start(t, typed.get("start")),
                              "min": _number(t, typed.get("min")),
                              "max": _number(t, typed.get("max")),
                              "description": sv.get("description")})
    vr_of_index = [v["vr"] for v in variables]
    structure: dict[str, list] = {"outputs": [], "initial_unknowns": []}
    ms = root.find("ModelStructure")
    if ms is not None:
        if fmi3:
            for tag, key in (("Output", "outputs"), ("InitialUnknown", "initial_unknowns")):
                for u in ms.findall(tag):
                    d = u.get("dependencies")
                    structure[key].append([int(u.get("valueReference")),
                                           None if d is None else [int(x) for x in d.split()]])
        else:
            for group, key in (("Outputs", "outputs"), ("InitialUnknowns", "initial_unknowns")):
                el = ms.find(group)
                for u in (el if el is not None else ()):
                    d = u.get("dependencies")
                    structure[key].append([
                        vr_of_index[int(u.get("index")) - 1],
                        None if d is None else [vr_of_index[int(x) - 1] for x in d.split()]])
    de = root.find("DefaultExperiment")
    units = {}
    ud = root.find("UnitDefinitions")
    for u in (ud if ud is not None else ()):
        bu = u.find("BaseUnit")
        units[u.get("name")] = {} if bu is None else {k: int(x) for k, x in bu.attrib.items()}
    return {
        "fmi": "3.0" if fmi3 else "2.0",
        "model": root.get("modelName"),
        "description": root.get("description"),
        "experiment": {k: float(x) for k, x in de.attrib.items()} if de is not None else None,
        "variables": variables,
        "structure": structure,
        "units": units,
    }


def contracts_of(folder: Path) -> dict[str, dict]:
    """``kind/Name`` -> contract of every FMU under ``folder`` (``pythonfmu/IT2AFSTC``,
    ``native/TwoLinkArm``, ``native-fmi3/TwoLinkArm``)."""
    out = {}
    for fmu in sorted(Path(folder).rglob("*.fmu")):
        kind = {"native": "native", "native-fmi3": "native-fmi3"}.get(fmu.parent.name,
                                                                        "pythonfmu")
        with zipfile.ZipFile(fmu) as z:
            out[f"{kind}/{fmu.stem}"] = contract(z.read("modelDescription.xml"))
    return out


if __name__ == "__main__":
    Path(sys.argv[2]).write_text(json.dumps(contracts_of(Path(sys.argv[1])), indent=0,
                                            sort_keys=True) + "\n")

"""One declaration per FMU: read the model packages' plain-data declarations and check them.

The model packages declare their FMUs as plain dicts (``fmu_controller.declaration.declare``,
``fmu_plant.declaration.declare``; they import nothing of this package). This module finds the
package of an FMU (:func:`model_package`), asks it (:func:`declare`) and reads the dict into a
checked :class:`Declaration` of :class:`~fmu_export.model_description.Var`
(:func:`read_declaration`), from which every rendering is made: the pythonfmu FMU's model
description (:mod:`fmu_export.fmu_slaves`), the native FMI 2.0 and 3.0 model descriptions and
the C variable table (:mod:`fmu_export.native_build`, :mod:`fmu_export.native_variables`).
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from .model_description import UNIT_DEFINITIONS, Var

__all__ = ["MODEL_PACKAGES", "Declaration", "declare", "model_package", "read_declaration"]

#: The model packages that declare FMUs, in lookup order.
MODEL_PACKAGES = ("fmu_controller", "fmu_plant")
_GENERIC = {"GenericController": "fmu_controller", "GenericReference": "fmu_plant"}
_VAR_KEYS = {"name", "type", "causality", "start", "variability", "initial", "unit",
             "description", "min", "max", "depends", "init_depends", "inert"}


@dataclass(frozen=True)
class Declaration:
    """The checked declaration of one FMU.

    Attributes
    ----------
    model : str
        The declared model (``IT2AFSTC``, ..., ``GenericController``, ``GenericReference``).
    description : str
    variables : tuple of Var
        In value-reference order (value reference = position); outputs carry the
        ModelStructure (``depends``, ``init_depends``).
    experiment : (start, stop, step)
        The DefaultExperiment.
    units : dict
        Unit definitions beyond :data:`~fmu_export.model_description.UNIT_DEFINITIONS`.
    options : dict
        Co-simulation capabilities of the model (kind-independent).
    extra : dict
        Everything else the package declared (a controller's ``config`` and ``interface``).
    """

    model: str
    description: str
    variables: tuple[Var, ...]
    experiment: tuple[float, float, float]
    units: dict[str, dict[str, int]] = field(default_factory=dict)
    options: dict[str, bool] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)

    def variable(self, name: str) -> Var:
        """The variable ``name`` (KeyError naming it when there is none)."""
        for v in self.variables:
            if v.name == name:
                return v
        raise KeyError(f"{self.model} declares no variable {name!r}")


def read_declaration(data: Mapping[str, Any]) -> Declaration:
    """Check a package's plain-dict declaration and read it into a :class:`Declaration`:
    unknown keys, duplicate names, unknown units and dependencies on undeclared variables are
    refused (ValueError naming the variable)."""
    units = {str(u): {str(b): int(e) for b, e in dict(d).items()}
             for u, d in dict(data.get("units") or {}).items()}
    known_units = set(UNIT_DEFINITIONS) | set(units)
    variables: list[Var] = []
    names: set[str] = set()
    for raw in data["variables"]:
        unknown = set(raw) - _VAR_KEYS
        if unknown:
            raise ValueError(f"variable {raw.get('name')!r}: unknown key(s) {sorted(unknown)}")
        v = Var(**{k: (tuple(x) if k in ("depends",) and x is not None else x)
                   for k, x in raw.items()})
        if v.name in names:
            raise ValueError(f"duplicate variable name {v.name}")
        if v.unit is not None and v.unit not in known_units:
            raise ValueError(f"variable {v.name}: unit {v.unit!r} is neither predefined "
                             f"{sorted(UNIT_DEFINITIONS)} nor declared")
        names.add(v.name)
        variables.append(v)
    for v in variables:
        for d in [*v.depends, *(v.init_depends or ())]:
            if d not in names:
                raise ValueError(f"variable {v.name}: depends on undeclared {d!r}")
    t0, t1, dt = (float(x) for x in data["experiment"])
    rest = {k: x for k, x in data.items()
            if k not in ("model", "description", "variables", "experiment", "units", "options")}
    return Declaration(str(data["model"]), str(data["description"]), tuple(variables),
                       (t0, t1, dt), units, dict(data.get("options") or {}), rest)


def model_package(model: str, prefix: str = "") -> str:
    """The model package that declares ``model`` (``fmu_controller`` or ``fmu_plant``)."""
    if model in _GENERIC:
        return _GENERIC[model]
    for pkg in MODEL_PACKAGES:
        mod = importlib.import_module(f"{prefix}{pkg}.declaration")
        if model in mod.FMUS:
            return pkg
    raise ValueError(f"no model package declares an FMU {model!r}")


def declare(model: str, config: Mapping[str, Any] | None = None, package: str | None = None,
            prefix: str = "") -> Declaration:
    """The checked declaration of the FMU ``model`` (with ``config``, the parsed TOML of a
    generic FMU) from its model package (``package``, default :func:`model_package`;
    ``prefix``: the package the model packages are bundled under inside an FMU)."""
    pkg = package or model_package(model, prefix)
    mod = importlib.import_module(f"{prefix}{pkg}.declaration")
    return read_declaration(mod.declare(model, dict(config) if config is not None else None))

"""The one reader of a controller TOML (issue 18): configuration, FMU interface, reference names.

A controller TOML (README "A controller for another system") has the tables

``[fmu]``
    ``name``, ``description`` (strings), ``[fmu.variables]``, ``[fmu.units]``.
``[fmu.variables]``
    FMI names: ``state`` (n*p, ordered ``[x, x', ..., x^(n-1)]``), ``reference`` ((n+1)*p),
    ``control`` (k); optional units ``state_units``, ``reference_units``, ``control_unit``.
    Defaults: ``x[i]``, ``dx[i]``, ... (one ``d`` per derivative order), ``x_ref[i]``, ...,
    ``u[j]``.
``[fmu.units]``
    Extra units as SI base-unit exponents, e.g. ``V = { kg = 1, m = 2, s = -3, A = -1 }``.
``[controller]``
    The fields of :class:`~fmu_controller.config.ControllerConfig`, or ``preset = "NAME"`` plus
    the fields overriding it, and ``[controller.sizing]`` (:mod:`fmu_controller.sizing`);
    read by :func:`~fmu_controller.config.config_from_dict`.
``[reference]``
    Start values of the reference FMU (read by ``fmu_plant``'s ``GenericReference``).

:func:`read_controller_toml` returns all of it as plain data; ``config_from_dict``,
``fmu_controller.declaration.interface_from_config`` and the build use it. Pure: no FMI code.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from .config import ControllerConfig, config_from_dict

__all__ = ["BASE_UNITS", "ControllerToml", "InterfaceNames", "TOML_TABLES", "interface_names",
           "load_controller_toml", "read_controller_toml"]

#: The top-level tables of a controller TOML and the keys of the [fmu] tables.
TOML_TABLES = ("fmu", "controller", "reference")
_FMU_KEYS = ("name", "description", "variables", "units")
_VARIABLE_KEYS = ("state", "reference", "control", "state_units", "reference_units",
                  "control_unit")
#: FMI 2.0 / 3.0 ``<BaseUnit>`` exponents a unit of ``[fmu.units]`` may give.
BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


@dataclasses.dataclass(frozen=True)
class InterfaceNames:
    """FMI names and units of a controller's inputs and outputs (the fields of
    ``fmu_controller.declaration.Interface``): ``state`` n*p names, ``reference`` (n+1)*p,
    ``control`` k, their units (None = no unit)."""

    state: tuple[str, ...]
    reference: tuple[str, ...]
    control: tuple[str, ...]
    state_units: tuple[str | None, ...]
    reference_units: tuple[str | None, ...]
    control_unit: str | None


@dataclasses.dataclass(frozen=True)
class ControllerToml:
    """What a controller TOML declares: the configuration, the interface and the extra units.

    ``reference`` / ``reference_units`` (the reference FMU's outputs) are the interface's."""

    config: ControllerConfig
    interface: InterfaceNames
    units: dict[str, dict[str, int]]
    name: str | None = None
    description: str | None = None

    @property
    def reference(self) -> tuple[str, ...]:
        return self.interface.reference

    @property
    def reference_units(self) -> tuple[str | None, ...]:
        return self.interface.reference_units


def _table(toml: dict[str, Any], *keys: str) -> dict[str, Any]:
    t: Any = toml
    for k in keys:
        t = t.get(k, {}) if isinstance(t, dict) else None
    if not isinstance(t, dict):
        raise ValueError(f"[{'.'.join(keys)}]: expected a table, got {t!r}")
    return t


def _names(var: dict[str, Any], key: str, default: list[str], count: int, what: str
           ) -> tuple[str, ...]:
    names = var.get(key) or default
    if not (isinstance(names, list | tuple) and all(isinstance(x, str) and x for x in names)):
        raise ValueError(f"[fmu.variables] {key}: expected a list of {what} = {count} "
                         f"non-empty strings, got {names!r}")
    if len(names) != count:
        raise ValueError(f"[fmu.variables] {key} needs {what} = {count} names, got "
                         f"{len(names)}")
    return tuple(names)


def _units(var: dict[str, Any], key: str, count: int) -> tuple[str | None, ...]:
    units = var.get(key) or [None] * count
    ok = isinstance(units, list | tuple) and all(u is None or (isinstance(u, str) and u)
                                                 for u in units)
    if not ok or len(units) != count:
        raise ValueError(f"[fmu.variables] {key}: expected {count} unit names (one per name "
                         f"of {key.removesuffix('_units')}), got {units!r}")
    return tuple(units)


def interface_names(toml: dict[str, Any], n: int, p: int, k: int) -> InterfaceNames:
    """The FMI names and units of ``[fmu.variables]`` (or their defaults) for a controller of
    order ``n`` with ``p`` outputs and ``k`` inputs; ValueError naming the key."""
    var = _table(toml, "fmu", "variables")
    unknown = sorted(set(var) - set(_VARIABLE_KEYS))
    if unknown:
        raise ValueError(f"[fmu.variables]: unknown key(s) {unknown}; allowed: "
                         f"{list(_VARIABLE_KEYS)}")

    def default(base: str, orders: int) -> list[str]:
        # x[i], dx[i], ddx[i], ...: "d" repeated once per derivative order
        return ["d" * o + base + f"[{i + 1}]" for o in range(orders) for i in range(p)]

    state = _names(var, "state", default("x", n), n * p, "n*p")
    reference = _names(var, "reference", default("x_ref", n + 1), (n + 1) * p, "(n+1)*p")
    control = _names(var, "control", [f"u[{j + 1}]" for j in range(k)], k, "k")
    cu = var.get("control_unit")
    if cu is not None and not (isinstance(cu, str) and cu):
        raise ValueError(f"[fmu.variables] control_unit: expected a unit name, got {cu!r}")
    return InterfaceNames(state, reference, control, _units(var, "state_units", len(state)),
                          _units(var, "reference_units", len(reference)), cu)


def _declared_units(toml: dict[str, Any]) -> dict[str, dict[str, int]]:
    out = {}
    for name, exps in _table(toml, "fmu", "units").items():
        ok = isinstance(exps, dict) and all(
            b in BASE_UNITS and isinstance(e, int) and not isinstance(e, bool)
            for b, e in exps.items())
        if not ok:
            raise ValueError(f"[fmu.units] {name}: expected a table of integer exponents of "
                             f"{list(BASE_UNITS)}, e.g. {{ kg = 1, m = 2, s = -3, A = -1 }}, "
                             f"got {exps!r}")
        out[str(name)] = dict(exps)
    return out


def read_controller_toml(toml: dict[str, Any], source: str | Path | None = None
                         ) -> ControllerToml:
    """Read a parsed controller TOML (the module docstring); ValueError names the key and its
    allowed values, prefixed by ``source`` (the file) when given.

    Parameters
    ----------
    toml : dict
        The parsed TOML (``tomllib.load``).
    source : path, optional
        The file it was read from, for messages.
    """
    try:
        return _read(toml)
    except ValueError as exc:
        if source is None:
            raise
        raise ValueError(f"{source}: {exc}") from None


def _read(toml: dict[str, Any]) -> ControllerToml:
    if not isinstance(toml, dict):
        raise ValueError(f"expected a TOML document (tables), got {toml!r}")
    unknown = sorted(set(toml) - set(TOML_TABLES))
    if unknown:
        raise ValueError(f"unknown table(s) {unknown}; allowed: {list(TOML_TABLES)}")
    fmu = _table(toml, "fmu")
    unknown = sorted(set(fmu) - set(_FMU_KEYS))
    if unknown:
        raise ValueError(f"[fmu]: unknown key(s) {unknown}; allowed: {list(_FMU_KEYS)}")
    for key in ("name", "description"):
        if key in fmu and not isinstance(fmu[key], str):
            raise ValueError(f"[fmu] {key}: expected a string, got {fmu[key]!r}")
    if "controller" not in toml:
        raise ValueError("the TOML needs a [controller] table (ControllerConfig fields or "
                         "preset = \"NAME\")")
    cfg = config_from_dict(dict(_table(toml, "controller")))
    iface = interface_names(toml, cfg.n, cfg.p, cfg.k)
    return ControllerToml(cfg, iface, _declared_units(toml), fmu.get("name"),
                          fmu.get("description"))


def load_controller_toml(path: str | Path) -> ControllerToml:
    """Read a controller TOML file; errors (TOML syntax included) name the file."""
    try:
        import tomllib
    except ModuleNotFoundError:  # pragma: no cover - Python 3.10
        import tomli as tomllib
    try:
        with open(path, "rb") as f:
            toml = tomllib.load(f)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML: {exc}") from None
    return read_controller_toml(toml, source=path)

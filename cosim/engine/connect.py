"""``cosim connect``: an SSP system from a controller, a plant, a reference and an optional
sensor FMU, connected by their variable names, without writing Python.

The rules (README "Your own plant: a tutorial"), read from the model descriptions:

* every input of the controller is fed by the output of the same name of the reference,
  else of the sensor (an output ``NAME_meas`` or ``NAME_meas[i]`` measures ``NAME`` or
  ``NAME[i]``; the sensor's input of that name is fed by the plant), else of the plant;
* every output of the controller that is an input of the plant of the same name drives it
  (the control: ``u[j]``, or the names of the TOML's ``control``);
* both ends of a connection declaring different units is a warning (no conversion is added);
* every output of the reference must reach the controller, and so must at least one control
  output reach the plant; a plant input left open keeps its start value and is listed.

What does not fit (a file missing, a variable missing, a channel count that differs) is a
:class:`ConnectError` naming the FMU, the variable and what was expected; the command exits 2.
The FMUs are copied into the ``.ssp`` archive (or folder) under ``resources/`` and the SSD
names them relative to it, so the written system moves as one file.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the SSP module is imported when the command runs (a fast --help)
    from .ssp import Connection, System

__all__ = ["ConnectError", "Interface", "read_interface", "connect_system", "parse_parameters",
           "unit_mismatches", "format_plan", "add_connect_parser", "cmd_connect"]

#: component name of each role, in the order the SSP declares them
ROLES = ("Controller", "Plant", "Reference", "Sensor")
_INDEXED = re.compile(r"^(?P<base>.*?)(?P<index>\[[0-9, ]+\])?$")


class ConnectError(ValueError):
    """The FMUs given to ``cosim connect`` do not fit together (exit 2)."""


@dataclass(frozen=True)
class Interface:
    """Inputs, outputs and parameters of one FMU, in declaration order.

    ``path`` is the FMU as the user named it (for messages), ``variables`` name -> the fmpy
    ``ScalarVariable`` (type, unit, range for ``--param``)."""

    role: str
    path: Path
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    variables: dict[str, Any] = field(repr=False)


def read_interface(role: str, path: str | Path) -> Interface:
    """Read the interface of the FMU ``path`` (safely extracted, DOCTYPE refused).

    Raises
    ------
    ConnectError
        The file is missing or is no readable FMU.
    """
    from .master import MasterError, extract_fmu, load_model_description

    p = Path(path)
    if not p.is_file():
        raise ConnectError(f"--{role.lower()} {p}: no such file")
    try:
        md = load_model_description(extract_fmu(p), str(p), check_names=False)
    except MasterError as e:
        raise ConnectError(f"--{role.lower()} {p}: not a readable FMU ({e})") from None
    variables = {v.name: v for v in md.modelVariables}
    return Interface(role, p, tuple(n for n, v in variables.items() if v.causality == "input"),
                     tuple(n for n, v in variables.items() if v.causality == "output"),
                     variables)


def _channels(names: tuple[str, ...] | list[str], base: str) -> list[str]:
    """The names of ``names`` whose base (the name without ``[i]``) is ``base``."""
    return [n for n in names if _INDEXED.match(n)["base"] == base]


def _expected(need: str, what: Interface, offered: tuple[str, ...],
              wanted: Interface, wanted_names: tuple[str, ...]) -> str:
    """What ``need`` was expected from, naming the channel counts when its base matches."""
    base = _INDEXED.match(need)["base"]
    have, want = _channels(offered, base), _channels(wanted_names, base)
    if have:
        return (f"channel count mismatch: {wanted.role} {wanted.path} has {len(want)} "
                f"channel(s) of {base} ({', '.join(want)}), {what.role} {what.path} "
                f"{len(have)} ({', '.join(have)})")
    return f"{what.role} {what.path} has outputs {', '.join(offered) or '(none)'}"


def _measures(name: str) -> str:
    """The name a sensor output measures: ``q_meas[1]`` -> ``q[1]``, ``y_meas`` -> ``y``."""
    m = _INDEXED.match(name)
    base = m["base"]
    return (base[:-5] if base.endswith("_meas") else base) + (m["index"] or "")


def _sensor_connections(plant: Interface, sensor: Interface) -> dict[str, tuple[str, list]]:
    """Measured name -> (sensor output, connections plant -> sensor) of every sensor output
    that measures a plant output through the sensor input of that name."""
    from .ssp import Connection

    out: dict[str, tuple[str, list]] = {}
    for m in sensor.outputs:
        name = _measures(m)
        if name == m and name not in sensor.inputs:
            continue
        if name not in sensor.inputs:
            raise ConnectError(f"--sensor {sensor.path}: output {m!r} measures {name!r}, but "
                               f"the sensor has no input {name!r} (inputs: "
                               f"{', '.join(sensor.inputs) or '(none)'})")
        if name not in plant.outputs:
            raise ConnectError(f"--plant {plant.path}: no output {name!r} for the sensor's "
                               f"input {name!r}: "
                               + _expected(name, plant, plant.outputs, sensor, sensor.inputs))
        out[name] = (m, [Connection("Plant", name, "Sensor", name)])
    return out


def connect_system(controller: Interface, plant: Interface, reference: Interface,
                   sensor: Interface | None = None, name: str = "MySystem",
                   stop_time: float | None = None) -> tuple[System, list[str]]:
    """The system of the four roles connected by name (rules in the module docstring).

    Returns
    -------
    (System, list of str)
        The system (components ``Controller``, ``Plant``, ``Reference``, ``Sensor``) and the
        plant inputs left open.

    Raises
    ------
    ConnectError
        A controller input nobody feeds, a reference output the controller lacks, no control
        output reaching the plant (each naming the FMU, the variable and what was expected).
    """
    from .ssp import Connection, System

    measured = _sensor_connections(plant, sensor) if sensor is not None else {}
    cons: list[Connection] = []
    for v in controller.inputs:
        if v in reference.outputs:
            cons.append(Connection("Reference", v, "Controller", v))
        elif v in measured:
            m, feed = measured[v]
            cons += feed + [Connection("Sensor", m, "Controller", v)]
        elif v in plant.outputs:
            cons.append(Connection("Plant", v, "Controller", v))
        else:
            src = reference if v.endswith("_ref") or "_ref[" in v else plant
            raise ConnectError(
                f"--{src.role.lower()} {src.path}: no output {v!r} for the controller's input "
                f"{v!r} (controller {controller.path}): "
                + _expected(v, src, src.outputs, controller, controller.inputs))
    for v in reference.outputs:
        if v not in controller.inputs:
            raise ConnectError(
                f"--reference {reference.path}: output {v!r} is no input of the controller "
                f"{controller.path}: " + _expected(v, reference, reference.outputs,
                                                   controller, controller.inputs))
    control = [v for v in controller.outputs if v in plant.inputs]
    if not control:
        raise ConnectError(
            f"--plant {plant.path}: none of its inputs ({', '.join(plant.inputs) or 'none'}) "
            f"is an output of the controller {controller.path} (outputs: "
            f"{', '.join(controller.outputs)}); name the plant's inputs in the controller "
            "TOML's [fmu.variables] control")
    cons += [Connection("Controller", v, "Plant", v) for v in control]
    components = {"Controller": controller.path.resolve(), "Plant": plant.path.resolve(),
                  "Reference": reference.path.resolve()}
    if sensor is not None:
        components["Sensor"] = sensor.path.resolve()
    open_inputs = [v for v in plant.inputs if v not in control]
    return System(name=name, components=components, connections=cons,
                  stop_time=stop_time), open_inputs


def parse_parameters(items: list[str] | None,
                     interfaces: dict[str, Interface]) -> dict[str, Any]:
    """``["Comp.var=value", ...]`` -> ``{"Comp.var": typed value}``, each checked against the
    variable's type and declared range (:func:`cosim.engine.bounds.check_value`)."""
    from .bounds import check_value

    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        comp, dot, var = key.strip().partition(".")
        if not sep or not dot or not var:
            raise ConnectError(f"--param {item!r}: expected COMPONENT.VARIABLE=VALUE "
                               f"(components: {', '.join(interfaces)})")
        if comp not in interfaces:
            raise ConnectError(f"--param {item!r}: no component {comp!r} "
                               f"(components: {', '.join(interfaces)})")
        itf = interfaces[comp]
        v = itf.variables.get(var)
        if v is None or v.causality not in ("parameter", "input"):
            params = [n for n, x in itf.variables.items() if x.causality == "parameter"]
            raise ConnectError(f"--param {item!r}: {comp} ({itf.path}) has no parameter "
                               f"{var!r} (parameters: {', '.join(params[:12]) or 'none'}"
                               f"{', ...' if len(params) > 12 else ''})")
        try:
            out[f"{comp}.{var}"] = check_value(v, value.strip(), f"--param {comp}.{var}")
        except ValueError as e:
            raise ConnectError(str(e)) from None
    return out


def _unit(itf: Interface, name: str) -> str | None:
    v = itf.variables[name]
    unit = getattr(v, "unit", None)
    if not unit and getattr(v, "declaredType", None) is not None:
        unit = getattr(v.declaredType, "unit", None)
    return unit or None


def unit_mismatches(system: System, interfaces: dict[str, Interface]) -> list[str]:
    """Connections whose two ends both declare a unit and the units differ (a value passed
    as it is: ``cosim connect`` adds no conversion)."""
    out = []
    for c in system.connections:
        a = _unit(interfaces[c.start_element], c.start_connector)
        b = _unit(interfaces[c.end_element], c.end_connector)
        if a and b and a != b:
            out.append(f"{c.start} [{a}] -> {c.end} [{b}]: the units differ (the value is "
                       "passed unconverted)")
    return out


def format_plan(system: System, interfaces: dict[str, Interface],
                open_inputs: list[str]) -> str:
    """The components, connections, parameters and open plant inputs, one per line."""
    lines = [f"system {system.name}: {len(system.components)} components, "
             f"{len(system.connections)} connections"]
    for comp in system.components:
        lines.append(f"  {comp:<10} {interfaces[comp].path}")
    lines.append("connections:")
    for c in system.connections:
        unit = _unit(interfaces[c.start_element], c.start_connector)
        lines.append(f"  {c.start} -> {c.end}" + (f"  [{unit}]" if unit else ""))
    for k, v in system.parameters.items():
        lines.append(f"parameter {k} = {v!r}")
    for v in open_inputs:
        lines.append(f"open: Plant.{v} is connected to nothing (keeps its start value)")
    return "\n".join(lines)


def add_connect_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``cosim connect``."""
    p = subparsers.add_parser(
        "connect", help="write an SSP connecting controller, plant, reference (and sensor)",
        description="Connect a controller, a plant, a reference and an optional sensor FMU "
                    "by their variable names and write the system as SSP 1.0 (the FMUs "
                    "inside the .ssp).")
    p.add_argument("--controller", required=True, metavar="FMU", help="controller FMU")
    p.add_argument("--plant", required=True, metavar="FMU", help="plant FMU")
    p.add_argument("--reference", required=True, metavar="FMU", help="reference FMU")
    p.add_argument("--sensor", metavar="FMU", help="optional sensor FMU (plant -> controller)")
    p.add_argument("--out", metavar="SYSTEM.ssp",
                   help="the .ssp archive (a folder without the .ssp suffix); required "
                        "unless --dry-run")
    p.add_argument("--param", action="append", metavar="COMP.VAR=VALUE",
                   help="parameter value stored in the SSP (repeatable)")
    p.add_argument("--stop-time", type=float, default=None, metavar="T",
                   help="the SSP's DefaultExperiment stop time in s")
    p.add_argument("--name", default=None, help="system name (default: the --out file stem)")
    p.add_argument("--dry-run", action="store_true",
                   help="print the components and connections, write nothing")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    p.set_defaults(func=cmd_connect)
    return p


def _build(args: argparse.Namespace) -> tuple[System, dict[str, Interface], list[str]]:
    if args.out is None and not args.dry_run:
        raise ConnectError("--out SYSTEM.ssp is required (or --dry-run)")
    if args.stop_time is not None and not (math.isfinite(args.stop_time)
                                           and args.stop_time > 0):
        raise ConnectError(f"--stop-time {args.stop_time!r}: must be finite and > 0")
    paths = {"Controller": args.controller, "Plant": args.plant,
             "Reference": args.reference, "Sensor": args.sensor}
    interfaces = {role: read_interface(role, path) for role, path in paths.items()
                  if path is not None}
    name = args.name or re.sub(r"^(?=[^A-Za-z_])|[^A-Za-z0-9_.-]", "_",
                               Path(args.out).stem if args.out else "MySystem")
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_.-]*", name):
        raise ConnectError(f"--name {name!r}: a letter or _ followed by letters, digits, "
                           "'_', '.', '-' (give --name when the file name has others)")
    system, open_inputs = connect_system(
        interfaces["Controller"], interfaces["Plant"], interfaces["Reference"],
        interfaces.get("Sensor"), name=name, stop_time=args.stop_time)
    system.parameters = parse_parameters(args.param, interfaces)
    return system, interfaces, open_inputs


def cmd_connect(args: argparse.Namespace) -> int:
    """Handler of ``cosim connect``: 0 written (or dry run), 2 when the FMUs do not fit."""
    from .safe_archive import ArchiveError, UnsafeXMLError
    from .ssp import SSPError, write_ssp

    try:
        system, interfaces, open_inputs = _build(args)
        print(format_plan(system, interfaces, open_inputs))
        for warning in unit_mismatches(system, interfaces):
            print(f"cosim connect: warning: {warning}", file=sys.stderr)
        if args.dry_run:
            print("dry run: nothing written")
            return 0
        out = write_ssp(args.out, system)
    except (ConnectError, SSPError, ArchiveError, UnsafeXMLError, ValueError, OSError) as e:
        if args.debug:
            raise
        print(f"cosim connect: error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {out}")
    return 0

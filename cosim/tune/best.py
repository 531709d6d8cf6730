"""``best.toml``: the tuned controller as a controller TOML that ``build_fmus.py --config``
builds (README "A controller for another system").

The starting controller's configuration (a preset's, or the ``[controller]`` of the TOML the
tuning started from) with the tuned FMU values written into its fields
(:func:`cosim.tune.space.config_values`), every field explicit; ``[fmu]`` keeps the start
TOML's interface, or for a preset the arm controllers' names and units, so the built FMU is a
drop-in for the same loop.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .space import config_values
from .spec import TuneError

__all__ = ["ARM_VARIABLES", "start_config", "toml_text", "write_best_toml"]

#: ``[fmu.variables]`` of the arm controllers (fmu_controller.declaration.ARM_INTERFACE).
ARM_VARIABLES = {
    "state": ["q[1]", "q[2]", "dq[1]", "dq[2]"],
    "reference": ["q_ref[1]", "q_ref[2]", "dq_ref[1]", "dq_ref[2]", "ddq_ref[1]",
                  "ddq_ref[2]"],
    "control": ["u[1]", "u[2]"],
    "state_units": ["rad", "rad", "rad/s", "rad/s"],
    "reference_units": ["rad", "rad", "rad/s", "rad/s", "rad/s2", "rad/s2"],
    "control_unit": "N.m",
}


def start_config(controller: str, model_name: str | None = None
                 ) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(config dict, [fmu] table)`` of the starting controller: a controller .toml, or a
    preset (by name, or the model name of an .fmu of a preset)."""
    from fmu_controller.config import paper_config, preset_name
    from fmu_controller.toml_config import load_controller_toml

    if controller.lower().endswith(".toml"):
        import tomllib

        try:
            ct = load_controller_toml(controller)
        except ValueError as e:
            raise TuneError(f"spec: [tune] controller: {e}") from None
        with open(controller, "rb") as f:
            fmu = dict(tomllib.load(f).get("fmu", {}))
        return ct.config.to_dict(), fmu
    name = model_name if controller.lower().endswith(".fmu") else controller
    try:
        cfg = paper_config(preset_name(name))
    except ValueError:
        raise TuneError(f"spec: [tune] controller = {controller!r}: best.toml needs the "
                        "controller's configuration: a preset (IT2AFSTC, FSTC, FSMC, "
                        "IT2AFSTCsmooth, ...) or a controller .toml") from None
    return cfg.to_dict(), {"variables": dict(ARM_VARIABLES)}


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise TuneError(f"best.toml: a non-finite value {v!r}")
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TuneError(f"best.toml: cannot write {v!r}")


def _key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else _value(k)


def toml_text(tables: Mapping[str, Mapping[str, Any]], header: str = "") -> str:
    """TOML of nested tables of scalars and (nested) lists (what a controller TOML holds)."""
    lines = [f"# {ln}" if ln else "#" for ln in header.splitlines()]

    def emit(prefix: str, table: Mapping[str, Any]) -> None:
        scalars = {k: v for k, v in table.items() if not isinstance(v, Mapping)}
        subs = {k: v for k, v in table.items() if isinstance(v, Mapping)}
        if prefix:
            lines.extend(["", f"[{prefix}]"])
        lines.extend(f"{_key(k)} = {_value(v)}" for k, v in scalars.items() if v is not None)
        for k, v in subs.items():
            emit(f"{prefix}.{_key(k)}" if prefix else _key(k), v)

    emit("", tables)
    return "\n".join(lines).lstrip("\n") + "\n"


def write_best_toml(path: Path, config: Mapping[str, Any], fmu: Mapping[str, Any],
                    values: Mapping[str, float], name: str, header: str = "") -> Path:
    """Write the tuned controller (``values``: FMU parameter -> value) as a controller TOML
    and check that the one reader reads it back. ``header`` (where it came from) is the
    file's first comment and the FMU's description: the start's description would describe
    the start."""
    from fmu_controller.toml_config import read_controller_toml

    cfg = config_values(config, values)
    cfg["name"] = name
    fmu_table = {k: v for k, v in fmu.items() if k in ("variables", "units")}
    doc = {"fmu": {"name": name.replace("-", "").replace(" ", ""),
                   **({"description": header} if header else {}), **fmu_table},
           "controller": cfg}
    text = toml_text(doc, header)
    import tomllib

    read_controller_toml(tomllib.loads(text), source=path)  # the build's reader accepts it
    path.write_text(text)
    return path

"""The paper's closed loop as an SSP system: its connections and its ``.ssp`` file.

Owns :func:`paper_connections` (Reference and Arm into the Controller, the Controller's torque
into the Arm, per the interface contract of the README) and :func:`write_paper_ssp` (the loop
of three FMUs written with :func:`cosim.engine.ssp.write_ssp`).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..engine.ssp import Connection, System, fmu_parameters, write_ssp

__all__ = ["paper_connections", "write_paper_ssp"]


def paper_connections(controller: str = "Controller", arm: str = "Arm",
                      reference: str = "Reference", p: int = 2) -> list[Connection]:
    """Connections of the paper loop (see the interface contract): Reference.q_ref, dq_ref,
    ddq_ref -> Controller; Arm.q, dq -> Controller; Controller.u -> Arm.u."""
    cons = []
    for i in range(1, p + 1):
        for v in ("q_ref", "dq_ref", "ddq_ref"):
            cons.append(Connection(reference, f"{v}[{i}]", controller, f"{v}[{i}]"))
    for i in range(1, p + 1):
        for v in ("q", "dq"):
            cons.append(Connection(arm, f"{v}[{i}]", controller, f"{v}[{i}]"))
    for i in range(1, p + 1):
        cons.append(Connection(controller, f"u[{i}]", arm, f"u[{i}]"))
    return cons


def write_paper_ssp(
    path: str | os.PathLike,
    controller_fmu: str | os.PathLike,
    arm_fmu: str | os.PathLike,
    reference_fmu: str | os.PathLike,
    parameters: Mapping[str, Any] | None = None,
    stop_time: float | None = 20.0,
    name: str = "PaperLoop",
    complete: bool = True,
    parameter_set: str = "run",
) -> Path:
    """Write the paper's closed loop as SSP 1.0 (components Controller, Arm, Reference).

    Parameters
    ----------
    path : path-like
        ``.ssp`` archive or folder.
    controller_fmu, arm_fmu, reference_fmu : path-like
        The FMU files (copied into ``resources/``).
    parameters : mapping, optional
        ``"Comp.var"`` -> value, e.g. ``{"Arm.coriolis_paper": True}``.
    stop_time : float or None
        ``DefaultExperiment`` stop time (20 s, the paper's run).
    name : str
        System name.
    complete : bool
        Also write every other parameter of the three FMUs at its start value, so the file
        states the whole run.
    parameter_set : str
        The one name of every component's parameter set: libcosim applies component sets,
        ecos applies the set of one name to the whole system (``init(parameter_set="run")``),
        so a single shared name makes every host apply every value.

    Returns
    -------
    Path
    """
    components = {"Controller": Path(controller_fmu), "Arm": Path(arm_fmu),
                  "Reference": Path(reference_fmu)}
    values: dict[str, Any] = {}
    if complete:
        for comp, fmu in components.items():
            for var, (_, start) in fmu_parameters(fmu).items():
                values[f"{comp}.{var}"] = start
    values.update(parameters or {})
    system = System(
        name=name,
        components=components,
        connections=paper_connections(),
        parameters=values,
        start_time=0.0,
        stop_time=stop_time,
    )
    return write_ssp(path, system, parameter_level="component", parameter_set=parameter_set)

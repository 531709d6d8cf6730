"""Validate FMUs: fmpy's validation plus this project's checks.

fmpy (``fmpy.validation.validate_fmu``, run on the safely extracted FMU) checks the schema,
variable names, the ModelStructure, start values, causality/variability combinations and units.
On top, for FMUs this project builds or runs:

* the archive is safe to extract (:mod:`cosim.engine.safe_archive`), modelDescription has no
  DOCTYPE;
* FMI 2.0 with a co-simulation interface, binary for this platform present;
* every Real input, output and parameter declares a unit -- a **warning**, not a problem:
  units are optional in FMI and in this project's build (a TOML controller without
  ``state_units`` is valid), so ``cosim validate`` reports them and still passes;
* every output states its ``dependencies`` (the master derives the Gauss-Seidel order and
  detects algebraic loops from them; absent means "depends on every input");
* Integer and Boolean variables are discrete (or fixed/tunable/constant parameters);
* outputs have a defined initial value (``InitialUnknowns`` or ``initial="exact"``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Problem", "validate_fmu", "format_problems"]


@dataclass(frozen=True)
class Problem:
    """One finding: ``source`` is ``"fmpy"`` or ``"cosim"``; ``severity`` ``"error"`` (the
    FMU fails validation) or ``"warning"`` (reported only)."""

    source: str
    message: str
    severity: str = "error"

    def __str__(self) -> str:
        tag = "warning: " if self.severity == "warning" else ""
        return f"[{self.source}] {tag}{self.message}"


def validate_fmu(path: str | os.PathLike) -> list[Problem]:
    """Validate one FMU file; an empty list means no problem found.

    Parameters
    ----------
    path : path-like
        The ``.fmu`` file.

    Returns
    -------
    list of Problem
    """
    from fmpy import platform
    from fmpy.validation import validate_fmu as fmpy_validate

    from .master import MasterError, extract_fmu, load_model_description

    p = Path(path)
    try:
        unzipdir = extract_fmu(p)
    except MasterError as e:
        return [Problem("cosim", str(e))]
    problems: list[Problem] = []
    try:
        md = load_model_description(unzipdir, p.name)
    except MasterError as e:
        return [Problem("cosim", str(e))]
    try:
        problems += [Problem("fmpy", m.strip()) for m in fmpy_validate(str(unzipdir))]
    except Exception as e:  # fmpy raises on unreadable descriptions
        problems.append(Problem("fmpy", f"validation failed: {e}"))

    if not str(md.fmiVersion).startswith("2."):
        problems.append(Problem("cosim", f"FMI version {md.fmiVersion}: the master runs 2.0"))
    if md.coSimulation is None:
        problems.append(Problem("cosim", "no co-simulation interface"))
    else:
        lib = unzipdir / "binaries" / platform / (md.coSimulation.modelIdentifier + ".so")
        if platform.startswith("linux") and not lib.is_file():
            problems.append(Problem("cosim", f"no binary for {platform} ({lib.name})"))
    for v in md.modelVariables:
        if v.type == "Real" and v.causality in ("input", "output", "parameter"):
            unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
            if not unit:
                problems.append(Problem("cosim", f"{v.name}: Real {v.causality} without a unit",
                                        "warning"))
        if v.type in ("Integer", "Boolean"):
            ok = v.variability == "discrete" or (
                v.causality in ("parameter", "calculatedParameter")
                and v.variability in ("fixed", "tunable", "constant")) or \
                v.variability == "constant"
            if not ok:
                problems.append(Problem("cosim", f"{v.name}: {v.type} with variability "
                                                 f"{v.variability!r} (should be discrete)"))
    outputs = {id(u.variable): u for u in md.outputs}
    initial = {id(u.variable) for u in md.initialUnknowns}
    for v in md.modelVariables:
        if v.causality != "output":
            continue
        u = outputs.get(id(v))
        if u is None:
            problems.append(Problem("cosim", f"{v.name}: output missing in ModelStructure"))
        elif u.dependencies is None:
            problems.append(Problem("cosim", f"{v.name}: output without dependencies "
                                             "(treated as depending on every input)"))
        if v.initial not in ("exact",) and id(v) not in initial:
            problems.append(Problem("cosim", f"{v.name}: output neither initial=\"exact\" nor "
                                             "listed in InitialUnknowns"))
    return problems


def format_problems(path: str | os.PathLike, problems: list[Problem]) -> str:
    """Human-readable report for one FMU (warnings alone still read OK)."""
    errors = [p for p in problems if p.severity != "warning"]
    warnings = len(problems) - len(errors)
    if not problems:
        return f"{path}: OK"
    if not errors:
        lines = [f"{path}: OK ({warnings} warning(s))"]
    else:
        lines = [f"{path}: {len(errors)} problem(s)"
                 + (f", {warnings} warning(s)" if warnings else "")]
    lines += [f"  {p}" for p in problems]
    return "\n".join(lines)

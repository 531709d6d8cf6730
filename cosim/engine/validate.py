"""Validate FMUs: fmpy's validation plus this project's checks.

fmpy (``fmpy.validation.validate_fmu``, run on the safely extracted FMU) checks the schema,
variable names, the ModelStructure, start values, causality/variability combinations and units.
On top, for FMUs this project builds or runs:

* the archive is safe to extract (:mod:`cosim.engine.safe_archive`), modelDescription has no
  DOCTYPE;
* the names the FMU gives that reach a loader are plain names inside the extracted folder
  (:func:`check_fmu_names`: ``modelIdentifier`` a C identifier, a pythonfmu FMU's
  ``resources/slavemodule.txt`` a plain module name with its script present);
* the model description's GUID is the binary's (:func:`check_guid`): for pythonfmu FMUs the
  GUID the slave script carries (``fmu_guid = '...'``, this project's builds); for other
  FMUs the GUID's text must appear in the shared library (FMUs compiled from C keep their
  instantiation token as a string constant and compare it in ``fmi2Instantiate``, which the
  master calls with the description's GUID);
* FMI 2.0 or 3.0 with a co-simulation interface, binary for this platform present
  (FMI 2.0 ``binaries/linux64``, FMI 3.0 ``binaries/x86_64-linux``);
* Integer and Boolean variables (FMI 3.0: IntN, UIntN, Boolean) are discrete (or
  fixed/tunable/constant parameters).

**Warnings** (reported, the FMU still passes: nothing of them breaks a run), each with its fix:

* a Real (Float64) input, output or parameter without a unit: units are optional in FMI and
  in this project's build (a TOML controller without ``state_units`` is valid);
* an output without ``dependencies``: the master then treats it as depending on every input
  (the derived order still puts a sampled-data controller first, :mod:`cosim.engine.order`),
  so the order and the algebraic-loop check are conservative, not wrong;
* an FMI 2.0 output neither ``initial="exact"`` nor listed in ``InitialUnknowns``: the value
  after initialisation is the FMU's, which the master reads before the first step.

pythonfmu 0.7 writes neither ``dependencies`` nor ``InitialUnknowns`` (its
``ModelStructure`` lists the outputs only), so every plain pythonfmu FMU gets these two
warnings; fmpy's own check of the same gaps is reported as a warning too (its message names
the ``InitialUnknowns`` it expected).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .fmu_checks import MAX_VARIABLES, check_fmu_names, check_guid
from .safe_archive import ArchiveError, UnsafeXMLError, check_xml_file

__all__ = ["Problem", "validate_fmu", "format_problems", "check_fmu_names", "check_guid",
           "structured_name_problems", "MAX_VARIABLES"]


# FMI 2.0 structured variable names (section 2.2.9), the grammar fmpy checks with a lark
# Earley parser (about 10 ms per name: 200,000 variables took over half an hour) as one regex
_QCHAR = r"[A-Za-z0-9_!#$%&()*+,\-./:;<>=?@\[\]^{}|~ ]"
_ESCAPE = r"""\\['"?\\abfnrtv]"""
_BNAME = rf"(?:[A-Za-z_][A-Za-z0-9_]*|'(?:{_QCHAR}|{_ESCAPE})+')"
_INDICES = r"(?:\[[0-9]+(?:,[0-9]+)*\])"
_IDENT = rf"{_BNAME}{_INDICES}?(?:\.{_BNAME}{_INDICES}?)*"
_STRUCTURED = re.compile(rf"(?:{_IDENT}|der\({_IDENT}(?:,[0-9]+)?\))\Z")


def structured_name_problems(md: Any) -> list[str]:
    """fmpy's variable-name check (``_validate_variable_names``) in linear time."""
    problems = []
    if getattr(md, "variableNamingConvention", "flat") == "structured":
        for v in md.modelVariables:
            if not _STRUCTURED.match(v.name):
                problems.append(f'"{v.name}" (line {v.sourceline}) is not a legal variable name '
                                'for naming convention "structured".')
    else:
        for v in md.modelVariables:
            for ch, what in (("\r", "carriage return"), ("\n", "line feed"), ("\t", "tab")):
                if ch in v.name:
                    problems.append(f'Variable "{v.name}" (line {v.sourceline}) contains an '
                                    f"illegal {what} character.")
    return problems


def _fmpy_problems(unzipdir: Path) -> tuple[list[str], Any]:
    """fmpy's ``validate_fmu`` (schema, uniqueness, ModelStructure, start values,
    causality/variability, units) with its variable-name check replaced by
    :func:`structured_name_problems`; also the description when it read (else None).
    Call only after the DOCTYPE check (:func:`cosim.engine.safe_archive.check_xml_file`)."""
    from fmpy import read_model_description
    from fmpy.model_description import ValidationError

    try:
        md = read_model_description(str(unzipdir), validate=True,
                                    validate_variable_names=False,
                                    validate_model_structure=True)
    except ValidationError as e:
        return list(e.problems), None
    except Exception as e:  # fmpy raises on unreadable descriptions
        return [f"validation failed: {e}"], None
    return structured_name_problems(md), md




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
    from fmpy import platform, platform_tuple

    from .master import MasterError, extract_fmu, load_model_description

    p = Path(path)
    try:
        unzipdir = extract_fmu(p)
    except MasterError as e:
        return [Problem("cosim", str(e))]
    problems: list[Problem] = []
    try:  # the DOCTYPE/ENTITY check, before any other parser sees the file
        check_xml_file(unzipdir / "modelDescription.xml")
    except (UnsafeXMLError, OSError) as e:
        return [Problem("cosim", f"{p.name}: {e}")]
    found, md = _fmpy_problems(unzipdir)  # read once (200,000 variables: seconds)
    problems += [Problem("fmpy", m.strip(), "warning" if _structure_gap(m) else "error")
                 for m in found]
    if md is None:
        try:
            md = load_model_description(unzipdir, p.name, check_names=False)
        except MasterError as e:
            return problems + [Problem("cosim", str(e))]
    if len(md.modelVariables) > MAX_VARIABLES:
        return [Problem("cosim", f"{len(md.modelVariables)} model variables exceed the "
                                 f"limit of {MAX_VARIABLES}")]
    if md.coSimulation is not None:
        try:
            check_fmu_names(unzipdir, md, p.name)
        except ArchiveError as e:
            return [Problem("cosim", str(e))]
        mismatch = check_guid(unzipdir, md, p.name)
        if mismatch:
            problems.append(Problem("cosim", mismatch))

    version = str(md.fmiVersion)
    fmi3 = version.startswith("3.")
    if not (version.startswith("2.") or fmi3):
        problems.append(Problem("cosim", f"FMI version {version}: the master runs 2.0 and 3.0"))
    if md.coSimulation is None:
        problems.append(Problem("cosim", "no co-simulation interface"))
    else:
        folder = platform_tuple if fmi3 else platform
        lib = unzipdir / "binaries" / folder / (md.coSimulation.modelIdentifier + ".so")
        if platform.startswith("linux") and not lib.is_file():
            problems.append(Problem("cosim", f"no binary for {folder} ({lib.name})"))
    pythonfmu = (unzipdir / "resources" / "slavemodule.txt").is_file()
    for v in md.modelVariables:
        if v.type in ("Real", "Float64", "Float32") and \
                v.causality in ("input", "output", "parameter"):
            unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
            if not unit:
                problems.append(Problem("cosim", f"{v.name}: {v.type} {v.causality} without a "
                                                 "unit", "warning"))
        if v.type in ("Integer", "Boolean") or (fmi3 and "Int" in v.type):
            ok = v.variability == "discrete" or (
                v.causality in ("parameter", "calculatedParameter")
                and v.variability in ("fixed", "tunable", "constant")) or \
                v.variability == "constant"
            if not ok:
                problems.append(Problem("cosim", f"{v.name}: {v.type} with variability "
                                                 f"{v.variability!r} (should be discrete)"))
    outputs = {id(u.variable): u for u in md.outputs}
    initial = {id(u.variable) for u in md.initialUnknowns}
    no_deps, no_initial = [], []
    for v in md.modelVariables:
        if v.causality != "output":
            continue
        u = outputs.get(id(v))
        if u is None:
            problems.append(Problem("cosim", f"{v.name}: output missing in ModelStructure"))
        elif u.dependencies is None:
            no_deps.append(v.name)
        if not fmi3 and v.initial not in ("exact",) and id(v) not in initial:
            no_initial.append(v.name)
    if no_deps:
        problems.append(Problem("cosim", f"output(s) {', '.join(no_deps)} without dependencies: "
                                         "the master takes each as depending on every input "
                                         "(fix: " + _DEPS_FIX[pythonfmu] + ")", "warning"))
    if no_initial:
        problems.append(Problem("cosim", f"output(s) {', '.join(no_initial)} neither "
                                         "initial=\"exact\" nor listed in InitialUnknowns: the "
                                         "master reads their values after initialisation (fix: "
                                + _INITIAL_FIX[pythonfmu] + ")", "warning"))
    return problems


_DEPS_FIX = {
    False: 'declare dependencies="..." on the <Unknown> of the output in ModelStructure '
           '(empty for none)',
    True: "pythonfmu 0.7 cannot declare them: add dependencies=\"\" (or the input indices) "
          "to the output's <Unknown> in the FMU's modelDescription.xml, or build the slave "
          "with this project's fmu_export, which declares them",
}
_INITIAL_FIX = {
    False: "list the output in <InitialUnknowns> or give it initial=\"exact\" and a start",
    True: "pythonfmu 0.7 writes no <InitialUnknowns>: give the output a start value "
          "(initial=\"exact\"), or add <InitialUnknowns> to the modelDescription.xml",
}


def _structure_gap(message: str) -> bool:
    """True for fmpy's findings about a ModelStructure that leaves out InitialUnknowns or
    dependencies (what pythonfmu 0.7 never writes): reported as warnings."""
    text = message.lower()
    return "initialunknown" in text or "initial unknown" in text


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

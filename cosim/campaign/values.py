"""The campaign's system and the checking of every value before the first run.

Owns finding (and building, when stale) the FMUs, the system templates the workers receive
(:func:`resolve_system`), and the value checks: names exist and are settable
(:func:`validate_names`), values lie within the modelDescription's min/max and pass the
physical sanity rules (:func:`validate_runs`).
"""

from __future__ import annotations

import hashlib
import math
import re
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fmu_export.build import STANDARD_FMUS as _BUILD_TABLE
from fmu_plant.declaration import PAPER_ARM

from .spec import PAPER_FMUS, CampaignError, CampaignSpec, RunSpec, is_fmu_name, metric_terms

__all__ = ["SYSTEM_PARAMS", "SystemTemplate", "channel_info", "resolve_system", "validate_names",
           "validate_runs"]


def _find_build_script() -> Path | None:
    for c in (Path.cwd() / "build_fmus.py", Path(__file__).resolve().parents[2] / "build_fmus.py"):
        if c.is_file():
            return c
    return None


#: The FMUs ``build_fmus.py`` builds (the only names a campaign may build when missing): the
#: build's own table, so a standard FMU added there (the presets) is known here too.
STANDARD_FMUS = tuple(_BUILD_TABLE)


def _ensure_fmus(fmu_dir: Path, names: Iterable[str], build: bool = True) -> dict[str, Path]:
    """Paths of ``names`` in ``fmu_dir``; with ``build``, the *standard* FMUs that are missing
    or stale pythonfmu builds of this project are (re)built there as ``cosim paper`` does
    (:func:`fmu_export.build.ensure_built`: one staleness rule, the build in a child process;
    native FMUs and other FMUs under a standard name are never overwritten). A name that is
    not a standard FMU and is missing is refused before anything is built; ``build=False``
    (``--check``) writes nothing."""
    names = list(dict.fromkeys(names))
    paths = {n: fmu_dir / f"{n}.fmu" for n in names}
    missing = [n for n, p in paths.items() if not p.is_file()]
    unknown = [n for n in missing if n not in STANDARD_FMUS]
    if unknown:
        have = sorted(p.stem for p in fmu_dir.glob("*.fmu")) if fmu_dir.is_dir() else []
        raise CampaignError(f"FMU(s) {', '.join(unknown)} not found in {fmu_dir} (have: "
                            f"{', '.join(have) or 'none'}; build_fmus.py builds "
                            f"{', '.join(STANDARD_FMUS)})")
    standard = [n for n in names if n in STANDARD_FMUS]
    if build and standard and _find_build_script() is not None:
        from fmu_export.build import ensure_built, outdated, recorded_source_hash
        from fmu_export.native_cache import recorded_source_hash as native_record

        # missing, or a pythonfmu build of this project from other sources (a native FMU or
        # an FMU of someone else under a standard name is the user's: never overwritten)
        todo = [n for n in outdated(fmu_dir, standard) if not paths[n].is_file() or (
            recorded_source_hash(paths[n]) is not None and native_record(paths[n]) is None)]
        if todo:
            print(f"cosim sweep: building {', '.join(todo)} into {fmu_dir}", file=sys.stderr)
            try:
                ensure_built(fmu_dir, todo)
            except RuntimeError as exc:
                raise CampaignError(f"building the FMUs failed:\n{exc}") from None
        missing = [n for n, p in paths.items() if not p.is_file()]
    if missing:
        raise CampaignError(f"FMU(s) {', '.join(missing)} not found in {fmu_dir} "
                            "(build them with: python build_fmus.py --out "
                            f"{fmu_dir})")
    return paths


def _paper_plant() -> dict[str, Any]:
    """The paper's plant switches on the Arm (the TwoLinkArm FMU's own defaults are the
    nominal arm): every paper-loop run sets them, a run's own value wins."""
    return {f"Arm.{k}": v for k, v in PAPER_ARM.items()}


@dataclass
class SystemTemplate:
    """A system whose components refer to FMU bytes by SHA-256 (portable to any worker)."""

    name: str
    components: dict[str, str]              # component -> sha256 of the FMU file
    connections: list[Any]
    parameters: dict[str, Any]
    start_time: float


def resolve_system(spec: CampaignSpec, keys: Iterable[str], build: bool = True
                   ) -> tuple[dict[str, SystemTemplate], dict[str, bytes], dict[str, Any]]:
    """The campaign's systems (one per system key), the FMU files by hash and, per system
    key, the modelDescriptions by component (for validation)."""
    from ..engine.master import MasterError, extract_fmu, load_model_description
    from ..engine.ssp import SSPError, read_system, replace_component
    from ..study.paper_ssp import paper_connections

    keys = list(dict.fromkeys(keys))
    files: dict[str, bytes] = {}
    systems: dict[str, SystemTemplate] = {}
    mds: dict[str, dict[str, Any]] = {}
    md_cache: dict[str, Any] = {}

    def add(path: Path) -> tuple[str, Any]:
        data = path.read_bytes()
        h = hashlib.sha256(data).hexdigest()
        files[h] = data
        if h not in md_cache:
            try:
                md_cache[h] = load_model_description(extract_fmu(path), path.name)
            except MasterError as e:
                raise CampaignError(str(e)) from None
        return h, md_cache[h]

    if spec.paper_loop:
        fname = {k: k if (spec.fmu_dir / f"{k}.fmu").is_file() else k.replace("-", "")
                 for k in keys}
        paths = _ensure_fmus(spec.fmu_dir, [*fname.values(), *PAPER_FMUS], build)
        for key in keys:
            comps = {"Controller": paths[fname[key]], "Arm": paths["TwoLinkArm"],
                     "Reference": paths["Reference"]}
            hashes, md = {}, {}
            for c, p in comps.items():
                hashes[c], md[c] = add(p)
            systems[key] = SystemTemplate(f"PaperLoop-{key}", hashes, paper_connections(),
                                           _paper_plant(), 0.0)
            mds[key] = md
    else:
        try:
            sysm = read_system(spec.ssp)
        except (SSPError, OSError) as e:
            raise CampaignError(f"system {spec.ssp}: {e}") from None
        for key in keys:
            variant = sysm
            if key != "ssp":  # a controller of the axis swapped into the controller component
                try:
                    variant, _ = replace_component(sysm, spec.controller_component,
                                                   spec.controllers[key])
                except SSPError as e:
                    raise CampaignError(f"system {spec.ssp}, controller {key}: {e}"
                                        + ("; name the SSP's controller component with "
                                           "[system] controller_component" if
                                           "has no component" in str(e) else "")) from None
            hashes, md = {}, {}
            for c, p in variant.components.items():
                hashes[c], md[c] = add(Path(p))
            systems[key] = SystemTemplate(variant.name, hashes, list(variant.connections),
                                          dict(variant.parameters),
                                          float(variant.start_time or 0.0))
            mds[key] = md
    return systems, files, mds


def _unit(v: Any) -> str:
    """The unit of a model variable (its own, else its declared type's), "" when none."""
    u = getattr(v, "unit", None)
    if not u and getattr(v, "declaredType", None) is not None:
        u = getattr(v.declaredType, "unit", None)
    return str(u or "")


def channel_info(spec: CampaignSpec, mds: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """Names and units of the metrics' channels, from the model descriptions: ``error`` and
    ``control`` (lists of ``"Comp.var"``), ``error_units``, ``control_units`` (per channel,
    "" where the FMU declares none; a unit that differs between the systems of the controller
    axis is given as ``"a|b"``) and the controller component's model name per system key."""
    out: dict[str, Any] = {"error": list(spec.error_vars), "control": list(spec.control_vars)}
    for kind, names in (("error", spec.error_vars), ("control", spec.control_vars)):
        units = []
        for name in names:
            comp, _, vname = metric_terms(name)[0].partition(".")
            found = []
            for md in mds.values():
                v = {x.name: x for x in md[comp].modelVariables}.get(vname) if comp in md \
                    else None
                if v is not None:
                    found.append(_unit(v))
            units.append("|".join(dict.fromkeys(found)))
        out[f"{kind}_units"] = units
    comp = "Controller" if spec.paper_loop else spec.controller_component
    out["models"] = {k: str(getattr(md[comp], "modelName", "") or "") for k, md in mds.items()
                     if comp in md}
    return out


def _bound(v: Any, attr: str) -> float | None:
    x = getattr(v, attr, None)
    if x is None:
        return None
    try:
        return float(x)
    except (TypeError, ValueError):
        return None


def _settable(v: Any) -> bool:
    if v.variability == "constant":
        return False
    if v.causality in ("parameter", "input"):
        return True
    return v.initial in ("exact", "approx")


#: Physical sanity: variable names -> (test, what it means).
_POSITIVE = {"m1": "a mass", "m2": "a mass", "l1": "a link length", "l2": "a link length",
             "substep": "an integrator sub-step", "q_range": "a universe radius",
             "dq_range": "a universe radius", "s_range": "a universe radius"}


#: Names (index stripped) whose value must be > 0, and String parameters' allowed values.
_POSITIVE_BASE = {"lambda": "a sliding-surface slope (eq. 7)"}
_CHOICES = {"integrator": ("dp5", "rk4")}
#: Internal steps of one communication step allowed to the arm (step / substep).
MAX_SUBSTEPS = 100_000


def _value_ok(v: Any, value: Any, label: str, step: float | None = None) -> str | None:
    t = {"Float64": "Real", "Int32": "Integer"}.get(v.type, v.type)  # FMI 3.0 names
    base = re.sub(r"\[[^\]]*\]$", "", v.name)
    if t == "String":
        allowed = _CHOICES.get(base)
        if allowed and value not in allowed:
            return f"{label} = {value!r} is not one of {', '.join(allowed)}"
        return None
    if t == "Boolean":
        if not isinstance(value, bool):
            return f"{label} = {value!r} is not a Boolean"
        return None
    if t in ("Integer", "Enumeration"):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                (isinstance(value, float) and not math.isfinite(value)) or int(value) != value:
            return f"{label} = {value!r} is not an integer"
        if not -(2**31) <= int(value) <= 2**31 - 1:
            return f"{label} = {value!r} is out of the 32-bit range [-2147483648, 2147483647]"
    elif t == "Real":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f"{label} = {value!r} is not a number"
        if not math.isfinite(value):
            return f"{label} = {value!r} is not finite"
    else:
        return None
    lo, hi = _bound(v, "min"), _bound(v, "max")
    if lo is not None and value < lo:
        return f"{label} = {value!r} is below its modelDescription min {lo!r}"
    if hi is not None and value > hi:
        return f"{label} = {value!r} is above its modelDescription max {hi!r}"
    if v.name in _POSITIVE and value <= 0:
        return f"{label} = {value!r} is outside its physical range (> 0: {_POSITIVE[v.name]})"
    if base in _POSITIVE_BASE and value <= 0:
        return (f"{label} = {value!r} is outside its physical range (> 0: "
                f"{_POSITIVE_BASE[base]})")
    if v.name == "substep" and step is not None and step / value > MAX_SUBSTEPS:
        return (f"{label} = {value!r} is too small for the step {step!r}: step / substep must "
                f"be <= {MAX_SUBSTEPS} (substep >= {step / MAX_SUBSTEPS:g})")
    return None


def validate_names(spec: CampaignSpec, mds: Mapping[str, Mapping[str, Any]]) -> None:
    """Check that every named variable exists and can be set, in every system of the
    campaign (raises :class:`CampaignError` naming it)."""
    for key, md in mds.items():
        varmap = {c: {v.name: v for v in m.modelVariables} for c, m in md.items()}
        for name in [*spec.fixed, *spec.grid, *[r.name for r in spec.random], *spec.derived]:
            if not is_fmu_name(name):
                continue
            comp, _, vname = name.partition(".")
            if comp not in varmap:
                raise CampaignError(f"parameter {name!r}: unknown component {comp!r} "
                                    f"(components: {', '.join(varmap)})")
            v = varmap[comp].get(vname)
            if v is None:
                raise CampaignError(f"parameter {name!r}: component {comp} "
                                    f"({key if comp == 'Controller' else comp}) has no "
                                    f"variable {vname!r}")
            if not _settable(v):
                raise CampaignError(f"parameter {name!r}: cannot be set (causality "
                                    f"{v.causality}, variability {v.variability})")
        for entry in [*spec.error_vars, *spec.control_vars, *spec.state_vars]:
            for var in metric_terms(entry):
                comp, _, vname = var.partition(".")
                if comp not in varmap or vname not in varmap[comp]:
                    raise CampaignError(f"metrics variable {var!r} does not exist in system "
                                        f"{key}")
        for comp in spec.sampled:
            if comp not in varmap:
                raise CampaignError(f"metrics.sampled: unknown component {comp!r}")


def validate_runs(spec: CampaignSpec, runs: Sequence[RunSpec],
                  mds: Mapping[str, Mapping[str, Any]]) -> None:
    """Check every value of every run before anything starts (see the module docstring).

    Raises
    ------
    CampaignError
        Naming the parameter (and the run) at fault.
    """
    validate_names(spec, mds)
    for run in runs:
        md = mds[run.system_key]
        varmap = {c: {v.name: v for v in m.modelVariables} for c, m in md.items()}
        for name, value in run.params.items():
            comp, _, vname = name.partition(".")
            msg = _value_ok(varmap[comp][vname], value, f"parameter {name}", spec.step)
            if msg:
                raise CampaignError(f"{msg} (run {run.run_id}; rejected before the campaign "
                                    "starts)")
        # coupled rule: mass variation keeps m_i(t) = m_i + dm_i sin(w t) > 0
        for comp, vs in varmap.items():
            if {"m1", "dm1", "m2", "dm2"} <= set(vs):
                _check_mass_variation(run, comp, vs)


def _effective(run: RunSpec, comp: str, vs: Mapping[str, Any], n: str) -> Any:
    """Value of ``comp.n`` in ``run``: the run's, else the system's, else the start value."""
    k = f"{comp}.{n}"
    if k in run.params:
        return run.params[k]
    t = SYSTEM_PARAMS.get(run.system_key, {}).get(k)
    if t is not None:
        return t
    start = vs[n].start
    if vs[n].type == "Boolean":
        return str(start).lower() in ("true", "1")
    return float(start) if start is not None else 0.0


def _check_mass_variation(run: RunSpec, comp: str, vs: Mapping[str, Any]) -> None:
    if "mass_variation" in vs and not _effective(run, comp, vs, "mass_variation"):
        return
    for i in (1, 2):
        m = float(_effective(run, comp, vs, f"m{i}"))
        dm = float(_effective(run, comp, vs, f"dm{i}"))
        if m - abs(dm) <= 0:
            name = f"{comp}.dm{i}" if f"{comp}.dm{i}" in run.params else f"{comp}.m{i}"
            raise CampaignError(
                f"parameter {name}: m{i} = {m!r} with mass variation amplitude dm{i} = "
                f"{dm!r} makes the mass non-positive (m{i} - |dm{i}| <= 0; run {run.run_id}; "
                "rejected before the campaign starts)")


SYSTEM_PARAMS: dict[str, dict[str, Any]] = {}

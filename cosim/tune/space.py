"""The search space: controller configuration fields <-> the controller FMU's parameters.

``[tune.space]`` names fields of the controller configuration (``lam``, ``s_radius``,
``gamma_a``, ``phi``, ``vel_tau``, ...); the controller FMU exposes them as parameters under
its own names (``lambda[i]``, ``s_range`` or ``s_range[i]``, ``gamma_a[i]``, ``phi[i]``, ...),
read from its model description. :func:`resolve_space` gives one search dimension per FMU
parameter (a field's range applies to each of its channels); :func:`config_values` maps a
trial's FMU values back onto the configuration, for ``best.toml``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from .spec import SpaceParam, TuneError

__all__ = ["Dimension", "FMU_BASE", "config_values", "resolve_space"]

#: Configuration field -> the base name of its FMU parameters (where the two differ).
FMU_BASE = {"lam": "lambda", "g_hat0": "G_hat0", "s_radius": "s_range",
            "state_radius": "state_range"}
#: The arm controllers' scalar universe radii: FMU name -> (field, channel slice of p).
_ARM_RANGES = {"q_range": ("state_radius", 0), "dq_range": ("state_radius", 1),
               "s_range": ("s_radius", 0)}
_NAME = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)(?:,(\d+))?\])?$")


@dataclass(frozen=True)
class Dimension:
    """One search dimension: an FMU parameter (``lambda[1]``), its range and start value."""

    name: str
    key: str
    lo: float
    hi: float
    log: bool
    start: float


def _split(name: str) -> tuple[str, tuple[int, ...]]:
    m = _NAME.match(name)
    if not m:
        return name, ()
    return m.group(1), tuple(int(g) for g in m.groups()[1:] if g is not None)


def _real_parameters(md: Any) -> dict[str, Any]:
    return {v.name: v for v in md.modelVariables if v.causality == "parameter"
            and v.type in ("Real", "Float64") and v.variability != "constant"}


def _candidates(param: SpaceParam, params: Mapping[str, Any]) -> list[str]:
    base = FMU_BASE.get(param.field, param.field)
    if param.field == "state_radius" and "q_range" in params:
        names = ["q_range", "dq_range"]
    else:
        names = [n for n in params if _split(n)[0] == base]
    if param.index:
        want = f"{base}[{','.join(str(i) for i in param.index)}]"
        if want not in params:
            scalar = [n for n in names if not _split(n)[1]]
            hint = (f" (this controller has one {scalar[0]} for every channel: give "
                    f"{param.field} without an index)") if scalar else ""
            raise TuneError(f"spec: [tune.space] {param.key}: the controller has no "
                            f"parameter {want}{hint}")
        return [want]
    return names


def resolve_space(space: Sequence[SpaceParam], md: Any, fmu: str) -> list[Dimension]:
    """The dimensions of ``space`` on the controller FMU whose model description is ``md``
    (named ``fmu`` in messages): every range within the parameter's declared min/max."""
    params = _real_parameters(md)
    fields = sorted({_field_of(n) for n in params} - {None})
    dims: list[Dimension] = []
    seen: dict[str, str] = {}
    for sp in space:
        names = _candidates(sp, params)
        if not names:
            raise TuneError(f"spec: [tune.space] {sp.key}: {fmu} has no parameter for the "
                            f"field {sp.field!r} (its tunable fields: {', '.join(fields)})")
        for n in names:
            if n in seen:
                raise TuneError(f"spec: [tune.space] {sp.key} and {seen[n]} both set {n}")
            seen[n] = sp.key
            v = params[n]
            lo_md = _float(getattr(v, "min", None))
            hi_md = _float(getattr(v, "max", None))
            if lo_md is not None and sp.lo < lo_md or hi_md is not None and sp.hi > hi_md:
                raise TuneError(f"spec: [tune.space] {sp.key} = [{sp.lo!r}, {sp.hi!r}]: {n} "
                                f"of {fmu} allows [{lo_md}, {hi_md}]")
            start = _float(v.start)
            dims.append(Dimension(n, sp.key, sp.lo, sp.hi, sp.log,
                                  start if start is not None else sp.lo))
    return dims


def _float(x: Any) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _field_of(name: str) -> str | None:
    base, _ = _split(name)
    if base in _ARM_RANGES:
        return _ARM_RANGES[base][0]
    inverse = {v: k for k, v in FMU_BASE.items()}
    if base in ("sample_period",) or base.endswith("_centre"):
        return None
    return inverse.get(base, base)


def config_values(config: Mapping[str, Any], values: Mapping[str, float]) -> dict[str, Any]:
    """``config`` (a ``ControllerConfig.to_dict()``) with the FMU parameter ``values`` of a
    trial written into their fields (``lambda[2]`` -> ``lam[1]``, the arm's ``s_range`` ->
    every ``s_radius``, ``q_range`` / ``dq_range`` -> the position / velocity radii)."""
    out = {k: (list(v) if isinstance(v, list) else v) for k, v in config.items()}
    p = int(config.get("p", 2))
    for name, value in values.items():
        base, idx = _split(name)
        x = float(value)
        if base in _ARM_RANGES and not idx:  # the arm's one range of every channel
            fld, block = _ARM_RANGES[base]
            vec = list(out[fld])
            lo = block * p
            vec[lo:lo + p] = [x] * p
            out[fld] = vec
            continue
        fld = _field_of(name)
        if fld is None:
            raise TuneError(f"parameter {name}: not a configuration field")
        if fld in ("phi", "gain_a0", "gain_b0") and fld not in out:  # None: 0 per channel
            out[fld] = [0.0] * p
        cur = out.get(fld)
        if not idx:
            out[fld] = [x] * len(cur) if isinstance(cur, list) else x
        elif len(idx) == 1:
            vec = list(cur)
            vec[idx[0] - 1] = x
            out[fld] = vec
        else:
            mat = [list(r) for r in cur]
            mat[idx[0] - 1][idx[1] - 1] = x
            out[fld] = mat
    return out

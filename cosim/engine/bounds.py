"""Bounds on the values that enter a co-simulation, checked before anything runs.

Every check raises :class:`ValueError` with a message naming the field and the allowed
range; the master turns it into a ``MasterError`` (CLI exit 2), the campaign into a
``CampaignError``. The bounds keep every run finite in time and memory:

* the communication step: finite, in [``MIN_STEP``, ``MAX_STEP``] s;
* start and stop time: finite, stop after start, a whole number of steps apart (to 1e-9
  relative), at most ``MAX_STEPS`` steps;
* the record: at most ``MAX_RECORD_BYTES`` (use a decimation or fewer variables);
* parameter values: Reals (FMI 3.0 Float64/Float32) finite, Integers (and Enumerations)
  within 32 bits (FMI 3.0 IntN/UIntN: within their type), both within the variable's declared
  ``min``/``max``; Booleans true/false/1/0/yes/no/on/off.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["MIN_STEP", "MAX_STEP", "MAX_STEPS", "MAX_RECORD_BYTES", "INT32", "check_step",
           "check_steps", "check_record_size", "check_value", "check_positive_int"]

MIN_STEP = 1e-9
MAX_STEP = 1e6
MAX_STEPS = 100_000_000
MAX_RECORD_BYTES = 2 * 1024**3
INT32 = (-(2**31), 2**31 - 1)


#: FMI 3.0 types checked as the FMI 2.0 type of the same kind
_FMI3_AS = {"Float64": "Real", "Float32": "Real", **{f"{u}Int{b}": "Integer"
                                                    for u in ("", "U") for b in (8, 16, 32, 64)}}
_INT_RANGE = {**{f"Int{b}": (-(2**(b - 1)), 2**(b - 1) - 1) for b in (8, 16, 32, 64)},
              **{f"UInt{b}": (0, 2**b - 1) for b in (8, 16, 32, 64)}}


def _finite(value: Any, field: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{field} = {value!r}: not a number") from None
    if not math.isfinite(x):
        raise ValueError(f"{field} = {value!r}: must be finite")
    return x


def check_step(step: Any, field: str = "step") -> float:
    """The communication step as a float in [MIN_STEP, MAX_STEP] s."""
    if isinstance(step, bool):
        raise ValueError(f"{field} = {step!r}: not a number")
    h = _finite(step, field)
    if not MIN_STEP <= h <= MAX_STEP:
        raise ValueError(f"{field} = {step!r}: must be in [{MIN_STEP:g}, {MAX_STEP:g}] s")
    return h


def check_steps(start: Any, stop: Any, step: float) -> int:
    """Number of steps from ``start`` to ``stop``: both finite, a whole number of steps
    (to 1e-9 relative) between 1 and MAX_STEPS."""
    t0 = _finite(start, "start_time")
    t1 = _finite(stop, "stop_time")
    if not t1 > t0:
        raise ValueError(f"stop_time = {stop!r}: must be after start_time = {start!r}")
    span = t1 - t0
    n = span / step
    if n > MAX_STEPS + 0.5:
        raise ValueError(f"stop_time = {stop!r} with step = {step!r}: {n:.4g} steps exceed "
                         f"the limit of {MAX_STEPS:g}")
    k = int(round(n))
    if k < 1 or abs(k * step - span) > 1e-9 * max(1.0, abs(span)):
        raise ValueError(f"stop_time = {stop!r}: not a whole number of steps of {step!r} from "
                         f"{start!r}")
    return k


def check_record_size(rows: int, columns: int, decimate: int) -> None:
    """Refuse a record larger than MAX_RECORD_BYTES (8 bytes per value)."""
    size = rows * max(columns, 1) * 8
    if size > MAX_RECORD_BYTES:
        raise ValueError(f"record of {rows} rows x {columns} variables ({size / 1024**3:.1f} GiB) "
                         f"exceeds {MAX_RECORD_BYTES / 1024**3:g} GiB: record fewer variables "
                         f"or decimate more (decimate = {decimate})")


def check_positive_int(value: Any, field: str, upper: int = INT32[1]) -> int:
    """An integer in [1, upper] (a decimation, a step multiple, a count)."""
    if isinstance(value, bool):
        raise ValueError(f"{field} = {value!r}: must be an integer in [1, {upper}]")
    try:
        f = float(value)
        k = int(f)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{field} = {value!r}: must be an integer in [1, {upper}]") from None
    if f != k or not 1 <= k <= upper:
        raise ValueError(f"{field} = {value!r}: must be an integer in [1, {upper}]")
    return k


def _declared(v: Any, attr: str) -> float | None:
    x = getattr(v, attr, None)
    if x is None and getattr(v, "declaredType", None) is not None:
        x = getattr(v.declaredType, attr, None)
    if x in (None, ""):
        return None
    try:
        return float(x)
    except (TypeError, ValueError):
        return None


def _in_declared_range(v: Any, x: float, field: str, value: Any) -> None:
    lo, hi = _declared(v, "min"), _declared(v, "max")
    if (lo is not None and x < lo) or (hi is not None and x > hi):
        rng = f"[{'-inf' if lo is None else f'{lo:g}'}, {'inf' if hi is None else f'{hi:g}'}]"
        raise ValueError(f"{field} = {value!r}: out of the declared range {rng}")


def check_value(v: Any, value: Any, field: str) -> Any:
    """``value`` converted to the type of the FMI variable ``v`` and checked (see the module
    docstring); raises ValueError naming ``field``."""
    t = _FMI3_AS.get(v.type, v.type)
    if t == "Real":
        if isinstance(value, bool):
            raise ValueError(f"{field} = {value!r}: not a Real value")
        x = _finite(value, field)
        _in_declared_range(v, x, field, value)
        return x
    if t in ("Integer", "Enumeration"):
        if isinstance(value, bool):
            raise ValueError(f"{field} = {value!r}: not an {t} value")
        try:
            f = float(value) if isinstance(value, str) else value
            k = int(f)
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"{field} = {value!r}: not an {t} value") from None
        if isinstance(f, float) and f != k:
            raise ValueError(f"{field} = {value!r}: not an {t} value")
        if isinstance(value, str) and "e" not in value.lower() and "." not in value:
            k = int(value.strip())  # exact for long decimal strings
        lo, hi = _INT_RANGE.get(v.type, INT32)
        if not lo <= k <= hi:
            raise ValueError(f"{field} = {value!r}: out of the {v.type} range [{lo}, {hi}]"
                             if v.type in _INT_RANGE else
                             f"{field} = {value!r}: out of the 32-bit range [{lo}, {hi}]")
        _in_declared_range(v, float(k), field, value)
        return k
    if t == "Boolean":
        if isinstance(value, str):
            s = value.strip().lower()
            if s in ("true", "1", "yes", "on"):
                return True
            if s in ("false", "0", "no", "off"):
                return False
            raise ValueError(f"{field} = {value!r}: not a Boolean (true/false)")
        if isinstance(value, (bool, int)) and value in (0, 1):
            return bool(value)
        raise ValueError(f"{field} = {value!r}: not a Boolean (true/false)")
    if t == "String":
        text = str(value)
        if "\x00" in text or len(text) > 10_000:
            raise ValueError(f"{field}: a String without NUL of at most 10000 characters")
        return text
    raise ValueError(f"{field}: type {t} is not supported")

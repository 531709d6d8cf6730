"""The variable table of a native FMU, generated from its declaration.

A native FMU has the same variables (names, value references, causalities, variabilities,
start values) as the pythonfmu FMU of the same name: both come from the FMU's declaration
(:func:`declared_variables`; :func:`parse_variables` reads the same from an FMI 2.0 model
description), and the C side is generated from it: ``model_variables.h`` (counts, and one
index macro per variable into the value array of its type) and ``model_variables.c`` (the table
the glue looks value references up in, and the start values).

Index macros: a type prefix (``R_`` Real, ``I_`` Integer, ``B_`` Boolean, ``S_`` String) and
the name with every character outside ``[A-Za-z0-9_]`` turned into ``_`` and trailing ``_``
stripped: ``q[1]`` -> ``R_q_1``, ``gamma_g[1,2]`` -> ``R_gamma_g_1_2``. For an array whose
elements are contiguous in row-major order (``x[1]``, ``x[2]``, ... or ``x[1,1]``, ``x[1,2]``,
...) also ``R_x`` (the first element) and ``R_x_LEN``. Two names that mangle alike are refused.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any
from xml.etree import ElementTree as ET

from .model_description import format_real

__all__ = ["NativeVariable", "declared_variables", "index_macro", "mangle", "parse_variables",
           "variables_header", "variables_source"]

_TYPES = {"Real": ("MODEL_REAL", "R"), "Integer": ("MODEL_INTEGER", "I"),
          "Boolean": ("MODEL_BOOLEAN", "B"), "String": ("MODEL_STRING", "S")}
_CAUSALITY = {"parameter": "MODEL_PARAMETER", "calculatedParameter": "MODEL_PARAMETER",
              "input": "MODEL_INPUT", "output": "MODEL_OUTPUT", "local": "MODEL_LOCAL"}
_VARIABILITY = {"constant": "MODEL_CONSTANT", "fixed": "MODEL_FIXED", "tunable": "MODEL_TUNABLE",
                "discrete": "MODEL_DISCRETE", "continuous": "MODEL_CONTINUOUS"}
_ARRAY_RE = re.compile(r"^([A-Za-z_][A-Za-z0-9_.]*)\[([0-9, ]+)\]$")
_STRING_CAPACITY = 64  # MODEL_STRING_CAPACITY of model.h


@dataclass(frozen=True)
class NativeVariable:
    """One scalar variable: FMI name, value reference, type, index in its type's array."""

    name: str
    vr: int
    type: str
    index: int
    causality: str
    variability: str
    start: float | int | bool | str | None


def mangle(name: str) -> str:
    """The C identifier stem of an FMI name (the one mangling of the project):
    ``gamma_g[1,2]`` -> ``gamma_g_1_2``."""
    return re.sub(r"[^A-Za-z0-9_]", "_", name).rstrip("_")


def index_macro(name: str, type_prefix: str = "R") -> str:
    """The index macro of an FMI name in ``model_variables.h``: ``R_gamma_g_1_2``."""
    return f"{type_prefix}_{mangle(name)}"


def declared_variables(variables: Sequence[Any]) -> list[NativeVariable]:
    """The native table of declared variables (``fmu_export.model_description.Var``, in
    value-reference order): value reference = position, index = position among its type."""
    counts = dict.fromkeys(_TYPES, 0)
    out: list[NativeVariable] = []
    for vr, v in enumerate(variables):
        if v.causality not in _CAUSALITY or v.variability not in _VARIABILITY:
            raise ValueError(f"variable {v.name!r}: causality {v.causality!r} / "
                             f"variability {v.variability!r} not supported")
        start = None if v.start is None or (v.causality == "output"
                                            and v.initial == "calculated") else v.start
        if start is not None:
            start = {"Real": float, "Integer": int, "Boolean": bool, "String": str}[v.type](start)
        out.append(NativeVariable(v.name, vr, v.type, counts[v.type], v.causality,
                                  v.variability, start))
        counts[v.type] += 1
    return out


def parse_variables(model_description: bytes | str) -> list[NativeVariable]:
    """The scalar variables of an FMI 2.0 model description, in document order."""
    root = ET.fromstring(model_description)
    counts = dict.fromkeys(_TYPES, 0)
    out: list[NativeVariable] = []
    for sv in root.iter("ScalarVariable"):
        el = next((c for c in sv if c.tag in _TYPES), None)
        if el is None:
            raise ValueError(f"variable {sv.get('name')!r}: no Real/Integer/Boolean/String")
        type_ = el.tag
        raw = el.get("start")
        start: float | int | bool | str | None
        if raw is None:
            start = None
        elif type_ == "Real":
            start = float(raw)
        elif type_ == "Integer":
            start = int(raw)
        elif type_ == "Boolean":
            start = raw in ("true", "1")
        else:
            start = raw
        causality = sv.get("causality", "local")
        variability = sv.get("variability", "continuous")
        if causality not in _CAUSALITY or variability not in _VARIABILITY:
            raise ValueError(f"variable {sv.get('name')!r}: causality {causality!r} / "
                             f"variability {variability!r} not supported")
        out.append(NativeVariable(sv.get("name", ""), int(sv.get("valueReference", "-1")),
                                  type_, counts[type_], causality, variability, start))
        counts[type_] += 1
    return out


def _index_macros(variables: list[NativeVariable]) -> list[str]:
    lines: list[str] = []
    seen: dict[str, str] = {}

    def define(macro: str, value: int, origin: str) -> None:
        if macro in seen:
            raise ValueError(f"variables {seen[macro]!r} and {origin!r} both map to C macro "
                             f"{macro}; rename one")
        seen[macro] = origin
        lines.append(f"#define {macro} {value}")

    arrays: dict[tuple[str, str], list[tuple[tuple[int, ...], NativeVariable]]] = {}
    for v in variables:
        prefix = _TYPES[v.type][1]
        define(f"{prefix}_{mangle(v.name)}", v.index, v.name)
        m = _ARRAY_RE.match(v.name)
        if m:
            idx = tuple(int(i) for i in m.group(2).split(","))
            arrays.setdefault((v.type, m.group(1)), []).append((idx, v))
    for (type_, base), elems in arrays.items():
        ordered = sorted(elems, key=lambda e: e[0])
        first = ordered[0][1].index
        contiguous = all(v.index == first + i for i, (_, v) in enumerate(ordered))
        shape = tuple(max(e[0][d] for e in ordered) for d in range(len(ordered[0][0])))
        if contiguous and math.prod(shape) == len(ordered) and ordered[0][0] == (1,) * len(shape):
            prefix = _TYPES[type_][1]
            define(f"{prefix}_{mangle(base)}", first, base + "[...]")
            define(f"{prefix}_{mangle(base)}_LEN", len(ordered), base + "[...] length")
    return lines


def variables_header(variables: list[NativeVariable], model_identifier: str,
                     instantiation_token: str) -> str:
    """Text of ``model_variables.h``."""
    counts = {t: sum(v.type == t for v in variables) for t in _TYPES}
    lines = [
        "/* model_variables.h - generated by fmu_export/native_variables.py; do not edit. */",
        "#ifndef FMU_EXPORT_MODEL_VARIABLES_H",
        "#define FMU_EXPORT_MODEL_VARIABLES_H",
        "",
        f'#define MODEL_IDENTIFIER "{model_identifier}"',
        f'#define MODEL_INSTANTIATION_TOKEN "{instantiation_token}"',
        f"#define MODEL_N_VARIABLES {len(variables)}",
        f"#define MODEL_N_REAL {counts['Real']}",
        f"#define MODEL_N_INTEGER {counts['Integer']}",
        f"#define MODEL_N_BOOLEAN {counts['Boolean']}",
        f"#define MODEL_N_STRING {counts['String']}",
        "",
        "/* index of each variable in the value array of its type */",
        *_index_macros(variables),
        "",
        "#endif /* FMU_EXPORT_MODEL_VARIABLES_H */",
        "",
    ]
    return "\n".join(lines)


def _c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _c_real(x: float) -> str:
    if math.isnan(x):
        return "(0.0 / 0.0)"
    if math.isinf(x):
        return "(1.0 / 0.0)" if x > 0 else "(-1.0 / 0.0)"
    return format_real(x)


def variables_source(variables: list[NativeVariable]) -> str:
    """Text of ``model_variables.c``: the variable table and the start values."""
    rows = [f"    {{{v.vr}u, {_TYPES[v.type][0]}, {v.index}, {_CAUSALITY[v.causality]}, "
            f"{_VARIABILITY[v.variability]}, {_c_string(v.name)}}},"
            for v in variables]
    real = [_c_real(float(v.start or 0.0)) for v in variables if v.type == "Real"]
    integer = [str(int(v.start or 0)) for v in variables if v.type == "Integer"]
    boolean = ["1" if v.start else "0" for v in variables if v.type == "Boolean"]
    string = []
    for v in variables:
        if v.type == "String":
            text = str(v.start or "")
            if len(text.encode()) >= _STRING_CAPACITY:
                raise ValueError(f"String {v.name!r}: start value longer than "
                                 f"{_STRING_CAPACITY - 1} bytes")
            string.append(_c_string(text))
    lines = [
        "/* model_variables.c - generated by fmu_export/native_variables.py; do not edit. */",
        '#include "model.h"',
        "",
        "const ModelVariable MODEL_VARIABLES[MODEL_N_VARIABLES + 1] = {",
        *rows,
        '    {0u, MODEL_REAL, -1, MODEL_LOCAL, MODEL_FIXED, ""} /* sentinel */',
        "};",
        "",
        f"const double MODEL_REAL_START[MODEL_N_REAL + 1] = {{{', '.join(real + ['0.0'])}}};",
        f"const int MODEL_INTEGER_START[MODEL_N_INTEGER + 1] = {{{', '.join(integer + ['0'])}}};",
        f"const int MODEL_BOOLEAN_START[MODEL_N_BOOLEAN + 1] = {{{', '.join(boolean + ['0'])}}};",
        "const char *const MODEL_STRING_START[MODEL_N_STRING + 1] = "
        f"{{{', '.join(string + ['0'])}}};",
        "",
    ]
    return "\n".join(lines)

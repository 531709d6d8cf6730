"""The build-time structure of a native controller: ``controller_config.h`` from a config.

The C controllers (``fmu_controller/c/``) are fixed-size: the structure of a
:class:`~fmu_controller.config.ControllerConfig` (``n``, ``p``, ``k``, the rule-base inputs,
the number and shape of the sets, the type reduction, the reaching law and the options) becomes
compile-time constants, so every array of the controller's state has a fixed size and the state
holds no pointers. The values a user tunes (``lambda``, ``gamma_*``, ``alpha``/``beta``/``mu``,
``G_hat0``, the universes' radii and centres, and the options ``phi``, ``g_floor``,
``velocity``, ``vel_tau``, ``diff_lipschitz``, ``err_tau``, ``leakage``, ``gain_a0``,
``gain_b0``) are not baked in:
they arrive as FMI parameters (``velocity`` as an FMI String). What
:func:`~fmu_controller.inert.inert_parameters` says of them is rendered as tables over the
run-time values it depends on (:func:`inert_tables`).

Structures the C code does not implement are refused with a ValueError naming the field and the
supported values (:data:`SUPPORTED`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any

from .config import VELOCITY_SOURCES, ControllerConfig
from .inert import fmu_parameter_names, inert_parameters, integral_gain_field
from .membership import MEAN_SPREAD_FRAC, TRIANGLE_FOU

__all__ = ["SUPPORTED", "C_SOURCES", "C_HEADERS", "check_supported", "bank_layout",
           "inert_tables", "render_controller_config"]

#: What the native controllers implement, per ControllerConfig field (other fields: any value).
SUPPORTED = {
    "mf": ("gauss_std", "gauss_mean", "triangular"),
    # checked for fuzzy = "it2" only (type-1 systems ignore it)
    "type_reduction": ("km", "ekm", "eiasc", "exhaustive", "nt", "bmm"),
}

#: The C sources of the controller math and its FMI model file, in ``fmu_controller/c/``.
C_SOURCES = ("membership.c", "type_reduction.c", "fuzzy_bank.c", "reaching.c", "projection.c",
             "differentiator.c", "controller.c", "controller_model.c")
C_HEADERS = ("membership.h", "type_reduction.h", "fuzzy_bank.h", "reaching.h", "projection.h",
             "differentiator.h", "controller.h")

# Largest exponent magnitude a rule's firing may reach (exp(-700) is a normal double): with
# more the firing of a rule can underflow to zero, for which the bank takes numpy's general
# (padded) path, which the C code does not implement.
_MAX_EXPONENT = 700.0
# Largest rule base of one system (keeps the per-step scratch on the stack small).
_MAX_RULES = 6561
# Every ControllerConfig field the C code knows (structure, options and tunable values). A field
# added to ControllerConfig later is refused unless it keeps its default, so a native build
# never silently drops an option the numpy controller honours.
_KNOWN_FIELDS = frozenset((
    "name", "reaching", "fuzzy", "n", "p", "k", "lam", "gamma_f", "gamma_g", "gamma_a",
    "gamma_b", "alpha", "beta", "mu", "g_hat0", "f_inputs", "g_inputs", "state_radius",
    "s_radius", "state_centre", "s_centre", "n_sets", "mf", "fou", "t1_width",
    "type_reduction", "leakage", "theta_bound", "u_max", "dead_zone", "on_invalid",
    "phi", "g_floor", "velocity", "diff_lipschitz", "vel_tau", "err_tau", "gain_a0",
    "gain_b0"))
_REACHING = {"fuzzy_super_twisting": 1, "super_twisting": 2, "sign": 3}
_MF = {"gauss_std": 1, "gauss_mean": 2, "triangular": 3}
_TYPE_REDUCTION = {"km": 1, "nt": 2, "bmm": 3, "ekm": 4, "eiasc": 5, "exhaustive": 6}


def _sigma_fractions(c: ControllerConfig) -> tuple[float, float]:
    """Gaussian sigmas as fractions of the set spacing (membership.make_partition): lower and
    upper for ``gauss_std`` (``fou`` for IT2, ``t1_width`` for type-1), ``t1_width`` for
    ``gauss_mean``; unused for triangles."""
    if c.mf == "gauss_std" and c.fuzzy == "it2":
        return float(c.fou[0]), float(c.fou[1])
    return float(c.t1_width), float(c.t1_width)


def bank_layout(c: ControllerConfig) -> dict[str, Any]:
    """The fuzzy bank of :class:`~fmu_controller.controllers.Controller` as plain numbers.

    Systems F (p rows), G (p k rows) and, for the fuzzy super-twisting law, a[1..p], b[1..p]
    (one row each over the bank input ``n p + i``); per system its inputs (bank slots), rows,
    rules and the offsets of its first entry, firing value, row and parameter.
    """
    n, p, k = c.n, c.p, c.k
    systems = [(tuple(c.f_input_indices), p), (tuple(c.g_input_indices), p * k)]
    if c.reaching == "fuzzy_super_twisting":
        systems += [((n * p + i,), 1) for _ in ("a", "b") for i in range(p)]
    out: dict[str, list[int]] = {k_: [] for k_ in ("nin", "rows", "rules", "entry0", "fire0",
                                                   "row0", "theta0", "slot")}
    entry = fire = row = theta = 0
    for slots, rows in systems:
        rules = c.n_sets ** len(slots)
        out["nin"].append(len(slots))
        out["rows"].append(rows)
        out["rules"].append(rules)
        out["entry0"].append(entry)
        out["fire0"].append(fire)
        out["row0"].append(row)
        out["theta0"].append(theta)
        out["slot"].extend(slots)
        entry += len(slots)
        fire += rules
        row += rows
        theta += rows * rules
    return {**out, "n_sys": len(systems), "n_entries": entry, "n_fire": fire, "n_rows": row,
            "size": theta, "max_rules": max(out["rules"]), "max_nin": max(out["nin"])}


def check_supported(c: ControllerConfig) -> None:
    """Raise ValueError naming the field and the supported values unless the C code implements
    the structure of ``c``."""
    if not isinstance(c, ControllerConfig):
        raise TypeError("config: expected a ControllerConfig")
    for f in dataclasses.fields(c):
        if f.name in _KNOWN_FIELDS:
            continue
        default = f.default if f.default is not dataclasses.MISSING else (
            f.default_factory() if f.default_factory is not dataclasses.MISSING else None)
        if getattr(c, f.name) != default:
            raise ValueError(f"{f.name}: the native controllers do not implement this option; "
                             f"supported: its default {default!r} only, got "
                             f"{getattr(c, f.name)!r}")
    if c.mf not in SUPPORTED["mf"]:
        raise ValueError(f"mf: the native controllers implement {SUPPORTED['mf']}, "
                         f"got {c.mf!r}")
    if c.fuzzy == "it2" and c.type_reduction not in SUPPORTED["type_reduction"]:
        raise ValueError(f"type_reduction: the native controllers implement "
                         f"{SUPPORTED['type_reduction']}, got {c.type_reduction!r}")
    layout = bank_layout(c)
    if layout["max_rules"] > _MAX_RULES:
        raise ValueError(f"n_sets, f_inputs, g_inputs: a rule base of {layout['max_rules']} "
                         f"rules; the native controllers take at most {_MAX_RULES} per system")
    if c.mf == "triangular" and c.n_sets < 2:
        raise ValueError(f"n_sets: triangular sets need n_sets >= 2, got {c.n_sets}")
    if c.mf == "triangular":
        return  # no exponentials; the lower triangles cover the universe (sum w_lower > 0)
    # Worst firing exponent of a rule: every input at the far end of its universe from the
    # set's centre (or mean), (distance / sigma)^2 / 2 per input, distance (n_sets - 1)
    # spacings (+ the spread of an uncertain mean).
    frac = _sigma_fractions(c)[0]
    spread = MEAN_SPREAD_FRAC if (c.mf == "gauss_mean" and c.fuzzy == "it2") else 0.0
    ratio = (max(c.n_sets - 1, 1) + spread) / frac
    worst = 0.5 * ratio * ratio * layout["max_nin"]
    if worst > _MAX_EXPONENT:
        fld = "fou" if (c.fuzzy == "it2" and c.mf == "gauss_std") else "t1_width"
        raise ValueError(f"n_sets, {fld}: a rule's firing can underflow to zero (exponent "
                         f"down to -{worst:.0f}); the native controllers need the firing "
                         f"exponent >= -{_MAX_EXPONENT:.0f}: fewer sets, fewer rule-base "
                         f"inputs or wider sets")


def inert_tables(c: ControllerConfig, ranges: str = "vector") -> dict[str, Any]:
    """:func:`~fmu_controller.inert.inert_parameters` as the tables the C model file reads.

    The function depends on the structure and on two run-time values (``velocity`` and which
    integral gains are zero), so it is evaluated here over them, the names as the FMU's
    parameters (:func:`~fmu_controller.inert.fmu_parameter_names` for ``ranges``, the
    interface's ``"arm"`` or ``"vector"``): per velocity source the
    inert names with every integral gain non-zero (``base``) and the names that a zero gain
    of output ``i`` adds (``if_zero``); the C code takes ``base`` plus ``if_zero`` of each
    zero gain (checked here to be what the function says with every gain zero).
    """
    gain = integral_gain_field(c)

    def at(velocity: str, zero: tuple[int, ...]) -> frozenset[str]:
        if velocity != "measured" and c.n != 2:
            velocity = "measured"  # refused at initialization anyway (x' needs n = 2)
        changes: dict[str, Any] = {"velocity": velocity}
        if gain is not None:
            changes[gain] = tuple(0.0 if i in zero else 1.0 for i in range(c.p))
        if gain == "gamma_a":  # a zero gain: a_i also starts at 0 (the C code checks both)
            changes["gain_a0"] = (0.0,) * c.p
        return fmu_parameter_names(inert_parameters(c.replace(**changes)), c.p, ranges)

    base = {v: at(v, ()) for v in VELOCITY_SOURCES}
    if_zero = {v: [at(v, (i,)) - base[v] for i in range(c.p)] for v in VELOCITY_SOURCES}
    for v in VELOCITY_SOURCES:
        union = base[v].union(*if_zero[v])
        if gain is not None and at(v, tuple(range(c.p))) != union:
            raise ValueError("inert_parameters: not separable per output; the native tables "
                             "cannot express it")
    names = sorted(set().union(*base.values(), *(s for v in if_zero.values() for s in v)))
    return {"gain": gain, "names": names,
            "base": [[int(nm in base[v]) for nm in names] for v in VELOCITY_SOURCES],
            "if_zero": [[[int(nm in s) for nm in names] for s in if_zero[v]]
                        for v in VELOCITY_SOURCES]}


def _inert_lines(c: ControllerConfig, ranges: str) -> list[str]:
    tab = inert_tables(c, ranges)
    gain = {None: 0, "gamma_a": 1, "alpha": 2}[tab["gain"]]

    def nested(rows: Any) -> str:
        if isinstance(rows, list):
            return "{" + ", ".join(nested(r) for r in rows) + "}"
        return str(rows)

    return [
        "/* run-time options: the velocity sources (config.VELOCITY_SOURCES order) and the",
        " * parameters without effect (fmu_controller/inert.py, rendered by inert_tables) */",
        f"#define CTL_N_VELOCITY {len(VELOCITY_SOURCES)}",
        "#define CTL_VELOCITY_NAMES {" + ", ".join(_c_string(v) for v in VELOCITY_SOURCES)
        + "}",
        f"#define CTL_VELOCITY_CHOICES {_c_string(repr(list(VELOCITY_SOURCES)))}",
        f"#define CTL_INTEGRAL_GAIN {gain} /* {tab['gain']} (1: gamma_a, 2: alpha, 0: none) */",
        f"#define CTL_N_INERT {len(tab['names'])}",
        "#define CTL_INERT_NAMES {" + ", ".join(_c_string(nm) for nm in tab["names"]) + "}",
        f"#define CTL_INERT_BASE {nested(tab['base'])}",
        f"#define CTL_INERT_IF_ZERO {nested(tab['if_zero'])}",
    ]


def _c_list(values: Sequence[Any]) -> str:
    return "{" + ", ".join(str(v) for v in values) + "}"


def _c_double(x: float) -> str:
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"expected a finite number, got {x!r}")
    return repr(x)


def _c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _interface_lines(c: ControllerConfig, interface: Any,
                     index_macro: Callable[[str], str]) -> list[str]:
    state = list(interface.state)
    reference = list(interface.reference)
    control = list(interface.control)
    if len(state) != c.n * c.p or len(reference) != (c.n + 1) * c.p or len(control) != c.k:
        raise ValueError(f"interface: expected {c.n * c.p} state, {(c.n + 1) * c.p} reference "
                         f"and {c.k} control names, got {len(state)}, {len(reference)}, "
                         f"{len(control)}")
    ranges = getattr(interface, "ranges", "vector")
    if ranges not in ("arm", "vector"):
        raise ValueError(f"interface.ranges: expected 'arm' or 'vector', got {ranges!r}")
    if ranges == "arm" and (c.n, c.p) != (2, 2):
        raise ValueError("interface.ranges: 'arm' (q_range, dq_range, s_range) needs n = p = 2")

    def idx(names: list[str]) -> str:
        return _c_list([index_macro(nm) for nm in names])

    def strs(names: list[str]) -> str:
        return "{" + ", ".join(_c_string(nm) for nm in names) + "}"

    return [
        "/* FMI interface (index macros of model_variables.h; used by controller_model.c) */",
        "#define CTL_HAS_INTERFACE 1",
        f"#define CTL_RANGES_ARM {int(ranges == 'arm')}",
        f"#define CTL_X_INDEX {idx(state)}",
        f"#define CTL_X_NAMES {strs(state)}",
        f"#define CTL_REF_INDEX {idx(reference)}",
        f"#define CTL_REF_NAMES {strs(reference)}",
        f"#define CTL_U_INDEX {idx(control)}",
        f"#define CTL_U_NAMES {strs(control)}",
    ]


def render_controller_config(config: ControllerConfig, interface: Any = None,
                             index_macro: Callable[[str], str] | None = None) -> str:
    """Text of ``controller_config.h`` for ``config``.

    Parameters
    ----------
    config : ControllerConfig
        Its structure is checked with :func:`check_supported`.
    interface : object with ``state``, ``reference``, ``control`` (FMI names) and ``ranges``
        (``"arm"`` or ``"vector"``), e.g. the ``Interface`` of the pythonfmu controller slaves;
        None leaves out the FMI part (the controller math alone, as the tests build it).
    index_macro : callable, optional
        With ``interface``: the C index macro of an FMI name in ``model_variables.h``
        (``fmu_export.native_variables.index_macro``; the export room owns the mangling).
    """
    check_supported(config)
    c = config
    lay = bank_layout(c)
    lo, up = _sigma_fractions(c)
    it2 = c.fuzzy == "it2"
    on = {"theta_bound": c.theta_bound is not None,
          "u_max": c.u_max is not None, "dead_zone": c.dead_zone > 0}
    lines = [
        "/* controller_config.h - generated by fmu_controller/native_config.py; do not edit.",
        f" * Controller {c.name!r}: the structure fixed at build time. */",
        "#ifndef FMU_CONTROLLER_CONTROLLER_CONFIG_H",
        "#define FMU_CONTROLLER_CONTROLLER_CONFIG_H",
        "",
        f"#define CTL_NAME {_c_string(c.name)}",
        f"#define CTL_N {c.n}",
        f"#define CTL_P {c.p}",
        f"#define CTL_K {c.k}",
        f"#define CTL_NP {c.n * c.p}",
        f"#define CTL_REACHING {_REACHING[c.reaching]} /* {c.reaching} */",
        f"#define CTL_IT2 {int(c.fuzzy == 'it2')}",
        f"#define CTL_N_SETS {c.n_sets}",
        f"#define CTL_SIGMA_LOWER_FRAC {_c_double(lo)}",
        f"#define CTL_SIGMA_UPPER_FRAC {_c_double(up)}",
        f"#define CTL_MF {_MF[c.mf]} /* {c.mf} */",
        f"#define CTL_MEAN_SPREAD_FRAC {_c_double(MEAN_SPREAD_FRAC if it2 else 0.0)}",
        f"#define CTL_TRI_FOU {_c_double(TRIANGLE_FOU if it2 else 0.0)}",
        f"#define CTL_TYPE_REDUCTION {_TYPE_REDUCTION.get(c.type_reduction, 1)} "
        f"/* {c.type_reduction if c.fuzzy == 'it2' else 'none (type-1)'} */",
        "",
        "/* options */",
        f"#define CTL_HAS_THETA_BOUND {int(on['theta_bound'])}",
        f"#define CTL_THETA_BOUND {_c_double(c.theta_bound or 0.0)}",
        f"#define CTL_HAS_U_MAX {int(on['u_max'])}",
        f"#define CTL_U_MAX {_c_double(c.u_max or 0.0)}",
        f"#define CTL_DEAD_ZONE_ON {int(on['dead_zone'])}",
        f"#define CTL_DEAD_ZONE {_c_double(c.dead_zone)}",
        f"#define CTL_ON_INVALID_HOLD {int(c.on_invalid == 'hold')}",
        "",
        *_inert_lines(c, getattr(interface, "ranges", "vector")),
        "",
        "/* the fuzzy bank (bank.py layout): F, G, then a[1..p], b[1..p] */",
        f"#define CTL_N_BANK_INPUTS {c.n * c.p + c.p}",
        f"#define CTL_N_SYS {lay['n_sys']}",
        f"#define CTL_N_ENTRIES {lay['n_entries']}",
        f"#define CTL_N_FIRE {lay['n_fire']}",
        f"#define CTL_N_ROWS {lay['n_rows']}",
        f"#define CTL_L {lay['size']}",
        f"#define CTL_MAX_RULES {lay['max_rules']}",
        f"#define CTL_SYS_NIN {_c_list(lay['nin'])}",
        f"#define CTL_SYS_ROWS {_c_list(lay['rows'])}",
        f"#define CTL_SYS_RULES {_c_list(lay['rules'])}",
        f"#define CTL_SYS_ENTRY0 {_c_list(lay['entry0'])}",
        f"#define CTL_SYS_FIRE0 {_c_list(lay['fire0'])}",
        f"#define CTL_SYS_ROW0 {_c_list(lay['row0'])}",
        f"#define CTL_SYS_THETA0 {_c_list(lay['theta0'])}",
        f"#define CTL_ENTRY_SLOT {_c_list(lay['slot'])}",
        "",
    ]
    if interface is not None:
        if index_macro is None:
            raise ValueError("an interface needs index_macro, the C index macro of an FMI name "
                             "(fmu_export.native_variables.index_macro: the one mangling)")
        lines += _interface_lines(c, interface, index_macro) + [""]
    else:
        lines += ["#define CTL_HAS_INTERFACE 0", ""]
    lines += ["#endif /* FMU_CONTROLLER_CONTROLLER_CONFIG_H */", ""]
    return "\n".join(lines)

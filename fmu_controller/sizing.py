"""Sizing rules of the presets beyond the paper, applied from what a user states (issue 18).

The presets of :func:`fmu_controller.config.paper_config` were sized for the paper's arm by
rules (its docstring); a controller TOML states its plant instead, in ``[controller.sizing]``,
and :func:`sized_fields` turns the statement into the ControllerConfig fields below. Pure
functions over plain dicts (no ControllerConfig: :mod:`fmu_controller.config` calls this).

====================  ===========================  =========================================
key                   allowed                      sets (where the preset uses the field)
====================  ===========================  =========================================
``error_band``        number > 0 (units of x)      ``s_radius_i = min(lam) * error_band``;
                                                   ``phi_i = 20 s_radius_i`` if the preset
                                                   has a boundary layer (phi > 0)
``sample_period``     number > 0 (s)               ``vel_tau = 1 / (16 max(lam))`` rounded
                                                   to one significant digit, refused unless
                                                   ``sample_period <= vel_tau / 5``, if the
                                                   preset low-passes the velocity
``state_scale``       n*p numbers > 0              ``state_radius = state_scale``
``input_gain_min``    number > 0                   ``g_floor = input_gain_min / 2`` if the
                                                   preset projects G-hat (g_floor > 0)
``velocity_noise``    number >= 0 (units of x')    ``gamma_b *= min(1, 2.5e-4 / noise)``
====================  ===========================  =========================================

A field the TOML gives itself and a key that sizes it cannot both be given (the caller
refuses it). With the paper's figures
(``lam = (5, 6)``, ``error_band = 0.01`` rad, ``sample_period = 1e-3`` s, ``state_scale =
pi/2``, ``input_gain_min = 1``, ``velocity_noise = 1e-3`` rad/s) the rules give the presets'
values. The reasons, measured on the paper's arm (README "Beyond the paper"):

* ``s_radius``: the gain systems must resolve the sign of ``s`` at the error band to hold
  (``s = e' + lam e`` is about ``lam e`` there); the paper's radius 1 cannot at 0.05 and
  limit-cycles.
* ``phi = 20 s_radius``: wider than the steady excursion of ``s``, so ``z`` integrates
  ``s / phi`` (a PI action) instead of a triangle wave of ``sign(s)``.
* ``vel_tau``: a cut-off 16x ``max(lam)`` rad/s, i.e. 15x the sliding-surface bandwidth: the
  lag is negligible for the loop while the sampled noise above it is removed; a low-pass needs
  a few samples per time constant to filter at all (``sample_period <= vel_tau / 5``).
* ``state_radius``: the universes cover the range of each state entry the plant visits (the
  paper's pi/2 for q and q').
* ``g_floor``: below the smallest ``|G_ii|`` the plant can have, so the projection never
  excludes the true input gains while ``sigma_min(G-hat) >= g_floor / sqrt(p)`` keeps
  ``G-hat^-1`` bounded.
* ``gamma_b``: the noise passed to ``u`` scales with ``b_i / s_radius_i``; for a velocity noise
  of std ``sigma_v`` the noise-free rate (the TOML's ``gamma_b``, else Table 1's) is scaled by
  ``2.5e-4 / sigma_v``, capped at 1 (the ``-smooth-noise`` preset: 1/4 at 1e-3 rad/s).
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["SIZING_KEYS", "round_1sig", "sized_fields"]

#: The keys of ``[controller.sizing]`` and their allowed values (for messages).
SIZING_KEYS: dict[str, str] = {
    "error_band": "a number > 0 (units of x)",
    "sample_period": "a number > 0 (s)",
    "state_scale": "n*p numbers > 0 (units of the state entries)",
    "input_gain_min": "a number > 0",
    "velocity_noise": "a number >= 0 (std, units of x')",
}

#: the noise level at which gamma_b keeps its noise-free value (2.5e-4 / sigma_v, capped at 1)
_NOISE_REF = 2.5e-4


def round_1sig(x: float) -> float:
    """``x > 0`` rounded to one significant digit (0.0104 -> 0.01, 0.0156 -> 0.02)."""
    return float(f"{x:.0e}")


def _number(key: str, v: Any, strict: bool = True) -> float:
    ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and (
        v > 0 if strict else v >= 0)
    if not ok:
        raise ValueError(f"[controller.sizing] {key}: expected {SIZING_KEYS[key]}, got {v!r}")
    return float(v)


def sized_fields(sizing: dict[str, Any], fields: dict[str, Any]) -> dict[str, Any]:
    """The ControllerConfig fields the sizing statement sets.

    Parameters
    ----------
    sizing : dict
        The ``[controller.sizing]`` table (keys of :data:`SIZING_KEYS`).
    fields : dict
        The preset's fields with the TOML's overrides applied (``lam``, ``n``, ``p``, ``phi``,
        ``velocity``, ``vel_tau``, ``g_floor``, ``gamma_b``), as plain values; ``gamma_b``
        is the noise-free rate (the TOML's, else Table 1's) when ``velocity_noise`` is given.

    Returns
    -------
    dict
        Field name -> value (tuples for vectors). ValueError names the key and its range.
    """
    unknown = sorted(set(sizing) - set(SIZING_KEYS))
    if unknown:
        raise ValueError(f"[controller.sizing]: unknown key(s) {unknown}; allowed: "
                         f"{sorted(SIZING_KEYS)}")
    lam = tuple(float(x) for x in fields["lam"])
    p, n = int(fields["p"]), int(fields["n"])
    out: dict[str, Any] = {}
    if "error_band" in sizing:
        e = _number("error_band", sizing["error_band"])
        out["s_radius"] = (min(lam) * e,) * p
        phi = fields.get("phi")
        if phi is not None and any(x > 0 for x in phi):
            out["phi"] = tuple(20.0 * r for r in out["s_radius"])
    if "sample_period" in sizing:
        h = _number("sample_period", sizing["sample_period"])
        if fields.get("velocity") == "lowpass":
            tau = out["vel_tau"] = round_1sig(1.0 / (16.0 * max(lam)))
            if h > tau / 5:
                raise ValueError(
                    f"[controller.sizing] sample_period: expected a number in (0, vel_tau / 5 "
                    f"= {tau / 5!r}] s (vel_tau = 1 / (16 max(lam)) = {tau!r} s; a low-pass "
                    f"needs 5 samples per time constant), got {h!r}")
    if "state_scale" in sizing:
        v = sizing["state_scale"]
        if not (isinstance(v, list | tuple) and len(v) == n * p):
            raise ValueError(f"[controller.sizing] state_scale: expected n*p = {n * p} numbers "
                             f"> 0, got {v!r}")
        out["state_radius"] = tuple(_number("state_scale", x) for x in v)
    if "input_gain_min" in sizing:
        g = _number("input_gain_min", sizing["input_gain_min"])
        if float(fields.get("g_floor", 0.0)) > 0:
            out["g_floor"] = g / 2
    if "velocity_noise" in sizing:
        sigma = _number("velocity_noise", sizing["velocity_noise"], strict=False)
        scale = 1.0 if sigma == 0 else min(1.0, _NOISE_REF / sigma)
        out["gamma_b"] = tuple(scale * float(g) for g in fields["gamma_b"])
    return out

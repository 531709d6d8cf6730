"""Which tunable values of a controller have no effect in its configuration ("inert").

One pure function, :func:`inert_parameters`, says it for a
:class:`~fmu_controller.config.ControllerConfig`: a value that the control law of that
configuration never reads, or reads only multiplied by a gain that is zero. Both kinds of
controller FMU log a change of an inert parameter at initialization (the pythonfmu slave
from this function, the native one from the tables that ``native_config`` renders from it),
and the parity test (``tests/test_parity_parameters.py``) expects every other parameter to
change the result.

Names are the ControllerConfig fields, one element per name: ``"vel_tau"`` for a scalar,
``"phi[1]"`` (1-based, as the FMU parameters) for element ``phi[0]`` of a vector.

The answer depends on the structure (``reaching``, ``p``) and on two run-time values only:
``velocity`` and which integral gains are zero (:func:`integral_gain_field`); the native
tables are rendered over exactly these.
"""

from __future__ import annotations

from .config import ControllerConfig

__all__ = ["fmu_parameter_names", "inert_parameters", "integral_gain_field"]


def integral_gain_field(cfg: ControllerConfig) -> str | None:
    """The field whose element ``i`` multiplies ``z_i`` in ``u_ST``: ``"gamma_a"`` (IT2-AFSTC,
    eq. 21: with ``gamma_a[i] = 0`` the learned gain ``a_i`` stays at its initial 0),
    ``"alpha"`` (FSTC, eq. 35) or None (FSMC: no integral term)."""
    return {"fuzzy_super_twisting": "gamma_a", "super_twisting": "alpha"}.get(cfg.reaching)


def _elements(field: str, count: int) -> set[str]:
    return {f"{field}[{i + 1}]" for i in range(count)}


def inert_parameters(cfg: ControllerConfig) -> frozenset[str]:
    """The parameters of ``cfg`` whose value does not change the controller's outputs.

    * the gains of the other reaching laws (``gamma_a``, ``gamma_b`` outside IT2-AFSTC,
      ``alpha``, ``beta`` outside FSTC, ``mu`` outside FSMC);
    * ``phi[i]`` for the sign law (no integral ``z``) and wherever the integral gain of output
      ``i`` is zero (``z_i`` is then multiplied by 0: ``gamma_a[i] = 0`` with
      ``gain_a0[i] = 0`` keeps ``a_i = 0``);
    * ``s_radius``, ``s_centre`` outside IT2-AFSTC (only its gain systems read ``s`` scaled);
    * ``vel_tau`` unless ``velocity = "lowpass"``, ``diff_lipschitz`` unless
      ``velocity = "levant"``.
    """
    p = cfg.p
    out: set[str] = set()
    if cfg.reaching != "fuzzy_super_twisting":
        out |= _elements("gamma_a", p) | _elements("gamma_b", p)
    if cfg.reaching != "super_twisting":
        out |= _elements("alpha", p) | _elements("beta", p)
    if cfg.reaching != "sign":
        out |= _elements("mu", p)
    gain = integral_gain_field(cfg)
    if gain is None:
        out |= _elements("phi", p)
    else:  # a_i stays 0 when it starts at 0 (gain_a0) and does not adapt (gamma_a)
        a0 = cfg.gain0_values[0] if gain == "gamma_a" else (0.0,) * p
        out |= {f"phi[{i + 1}]" for i, (g, g0) in enumerate(zip(getattr(cfg, gain), a0))
                if g == 0 and g0 == 0}
    if cfg.reaching != "fuzzy_super_twisting":  # no gain systems: s_radius feeds nothing
        out |= _elements("s_radius", p) | _elements("s_centre", p)
    if cfg.velocity != "lowpass":
        out.add("vel_tau")
    if cfg.velocity != "levant":
        out.add("diff_lipschitz")
    return frozenset(out)


def fmu_parameter_names(names: frozenset[str], p: int, ranges: str) -> frozenset[str]:
    """``names`` (of :func:`inert_parameters`) as the controller FMUs name their parameters:
    ``lam[i]`` is ``lambda[i]``, ``g_hat0[i,j]`` is ``G_hat0[i,j]``, ``s_radius[i]`` is
    ``s_range[i]`` (``ranges = "vector"``) or the one ``s_range`` of every output
    (``ranges = "arm"``: inert when every ``s_radius[i]`` is); the others keep their name."""
    out = set()
    for nm in names:
        base, _, rest = nm.partition("[")
        if base == "s_radius":
            if ranges == "vector":
                out.add("s_range[" + rest)
            elif all(f"s_radius[{i + 1}]" in names for i in range(p)):
                out.add("s_range")
            continue
        out.add({"lam": "lambda", "g_hat0": "G_hat0"}.get(base, base) + ("[" + rest if rest
                                                                         else ""))
    return frozenset(out)

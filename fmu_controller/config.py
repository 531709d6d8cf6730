"""Controller configuration as plain data, the paper's Table 1, and a TOML-able dict form.

Every field of :class:`ControllerConfig` is a number, a string or a tuple of them, so a config
round-trips through ``to_dict`` / :func:`config_from_dict` (and so through TOML or JSON).
:func:`config_from_dict` also reads a preset as the base (``preset = "NAME"``, the fields given
overriding it) and a sizing statement (``sizing = {...}``, :mod:`fmu_controller.sizing`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

__all__ = [
    "ControllerConfig",
    "PAPER_RUN_NAMES",
    "PRESET_NAMES",
    "paper_config",
    "config_from_dict",
    "preset_name",
]

VELOCITY_SOURCES = ("measured", "levant", "lowpass")
REACHING_LAWS = ("fuzzy_super_twisting", "super_twisting", "sign")
FUZZY_KINDS = ("it2", "t1")
MF_FAMILIES = ("gauss_std", "gauss_mean", "triangular")
PAPER_RUN_NAMES = ("IT2-AFSTC", "FSTC", "FSMC", "FSTC-high", "FSMC-high")
#: Presets beyond the paper (issue 13), built on IT2-AFSTC; see :func:`paper_config`.
PRESET_NAMES = ("IT2-AFSTC-smooth", "IT2-AFSTC-smooth-noise", "IT2-AFSTC-robust-G")

_HALF_PI = math.pi / 2
#: the fields whose length follows n, p, k (a preset's must be given when those change)
_DIMENSIONED = ("lam", "gamma_f", "gamma_g", "gamma_a", "gamma_b", "alpha", "beta", "mu",
                "g_hat0", "state_radius", "s_radius", "phi", "gain_a0", "gain_b0")


@dataclass(frozen=True)
class ControllerConfig:
    """Everything that defines one controller of the class of eq. 5.

    Dimensions: order ``n``, ``p`` outputs, ``k >= p`` inputs; the state is
    ``[x, x', ..., x^(n-1)]`` (``n p`` values). Vectors indexed by output have length ``p``;
    ``gamma_g`` and ``g_hat0`` are ``p x k`` nested tuples.

    Attributes
    ----------
    reaching : ``"fuzzy_super_twisting"`` (IT2-AFSTC, eqs 21-24), ``"super_twisting"`` (FSTC,
        eq. 35) or ``"sign"`` (FSMC, eq. 34).
    fuzzy : ``"it2"`` or ``"t1"``: the kind of the F-hat, G-hat (and gain) fuzzy systems.
    lam : sliding-surface slopes lambda_i (eq. 7), > 0.
    gamma_f, gamma_g, gamma_a, gamma_b : learning rates of eqs 13 and 24, >= 0: 0 means "do not
        adapt this estimate" (e.g. ``gamma_g`` with zero off-diagonals keeps those couplings at
        ``g_hat0``; ``gamma_a = 0`` switches the integral term ``u_a`` off), beyond the paper.
    alpha, beta : fixed super-twisting gains (FSTC); mu : sign gains (FSMC).
    g_hat0 : the initial G-hat (every rule of g_ij starts at g_hat0[i][j], so G-hat(x) = g_hat0).
    f_inputs, g_inputs : state indices feeding the F-hat and G-hat rule bases (default: the whole
        state for F-hat, the positions x for G-hat).
    state_radius : universe radius of each state component (inputs clipped to [c - r, c + r]).
    s_radius : universe radius of each s_i for the gain systems.
    state_centre, s_centre : universe centres c (None = 0: the paper's [-r, r]); a TOML may
        give ``state_universe = [[lo, hi], ...]`` / ``s_universe`` instead of centre and radius.
    n_sets, mf, fou, t1_width : the fuzzy partitions (see :mod:`fmu_controller.membership`).
    type_reduction : method of :func:`~fmu_controller.type_reduction.type_reduce`.
    leakage : sigma-modification towards the initial estimate,
        ``theta' = law - leakage * (theta - theta0)`` (0 = off). Leaking towards theta0 rather than
        0 keeps G-hat near its nominal value, so it stays invertible.
    theta_bound : projection of every theta onto ``[-theta_bound, theta_bound]`` (None = off).
    u_max : saturation of each u_j to ``[-u_max, u_max]`` (None = off).
    dead_zone : adaptation stops while ``|s_i| < dead_zone`` (0 = off).
    phi : boundary layer of z per output (beyond the paper): ``z_i`` integrates
        ``sat(s_i / phi_i)``; 0 = ``sign(s_i)`` as published; None = 0 for every output (see
        :func:`~fmu_controller.reaching.z_integrand`).
    g_floor : projection of the G-hat consequents after each step of eq. 13 (beyond the paper):
        every rule's square block stays row-diagonally dominant with margin ``g_floor`` and keeps
        the sign of G-hat(0)'s diagonal, so ``sigma_min(G-hat) >= g_floor / sqrt(p)``; 0 = off
        (see :mod:`fmu_controller.projection`).
    velocity : where the controller's ``x'`` comes from (beyond the paper, ``n = 2`` only):
        ``"measured"`` (as published), ``"levant"`` (Levant's robust exact differentiator of the
        measured ``x``, Lipschitz constant ``diff_lipschitz``) or ``"lowpass"`` (the measured
        ``x'`` through a first-order low-pass of time constant ``vel_tau``); see
        :mod:`fmu_controller.differentiator`.
    diff_lipschitz : ``L > 0`` of the differentiator, a bound of ``|x''|`` (1/s^2 units of x).
    vel_tau : time constant (s) of the velocity low-pass, > 0.
    err_tau : time constant (s) of a first-order low-pass of the tracking errors
        ``e^(m) = x_d^(m) - x^(m)`` (every ``m < n``) before the sliding surface (eq. 7), the
        term ``delta`` of eq. 11 and the gain systems' input (beyond the paper; 0 = off, as
        published). The reference is exact and the error slow, so the filter takes the
        measurement noise out of ``s`` at a lag of the error's own dynamics only, where a
        low-pass of the measured ``x`` would lag the whole trajectory.
    gain_a0, gain_b0 : the super-twisting gains ``a_i``, ``b_i`` the fuzzy gain systems start
        from (IT2-AFSTC only, beyond the paper; None = 0 for every output: theta_a = theta_b = 0,
        DESIGN.md's reading of the paper): every rule of ``theta_a(i)`` starts at
        ``-gain_a0_i`` and rule ``r`` of ``theta_b(i)``, centred at ``c_r`` on the universe
        ``[-1, 1]`` of ``s_i / s_radius_i``, at ``-gain_b0_i c_r``, so the law starts as FSTC's
        eq. 35 with ``alpha = gain_a0``, ``beta = gain_b0`` (its ``sign(s)`` smoothed by the
        partition) and adapts from there (see :meth:`FuzzySuperTwisting.systems
        <fmu_controller.reaching.FuzzySuperTwisting.systems>`); ``leakage`` then leaks
        towards these gains.
    on_invalid : ``"raise"`` (a non-finite measurement raises ValueError) or ``"hold"`` (the step
        returns the last u and leaves the state untouched).
    """

    name: str = "IT2-AFSTC"
    reaching: str = "fuzzy_super_twisting"
    fuzzy: str = "it2"
    n: int = 2
    p: int = 2
    k: int = 2
    lam: tuple = (5.0, 6.0)
    gamma_f: tuple = (130.0, 140.0)
    gamma_g: tuple = ((0.005, 0.003), (0.002, 0.004))
    gamma_a: tuple = (2800.0, 2880.0)
    gamma_b: tuple = (200.0, 120.0)
    alpha: tuple = (2.0, 3.0)
    beta: tuple = (6.0, 7.0)
    mu: tuple = (2.5, 2.2)
    g_hat0: tuple = ((2.0, 0.0), (0.0, 6.0))
    f_inputs: tuple | None = None
    g_inputs: tuple | None = None
    state_radius: tuple = (_HALF_PI, _HALF_PI, _HALF_PI, _HALF_PI)
    s_radius: tuple = (1.0, 1.0)
    state_centre: tuple | None = None
    s_centre: tuple | None = None
    n_sets: int = 3
    mf: str = "gauss_std"
    fou: tuple = (0.3, 0.5)
    t1_width: float = 0.4
    type_reduction: str = "km"
    leakage: float = 0.0
    theta_bound: float | None = None
    u_max: float | None = None
    dead_zone: float = 0.0
    phi: tuple | None = None
    g_floor: float = 0.0
    velocity: str = "measured"
    diff_lipschitz: float = 50.0
    vel_tau: float = 0.01
    err_tau: float = 0.0
    gain_a0: tuple | None = None
    gain_b0: tuple | None = None
    on_invalid: str = "raise"

    def __post_init__(self) -> None:
        _validate(self)

    @property
    def f_input_indices(self) -> tuple:
        return tuple(range(self.n * self.p)) if self.f_inputs is None else tuple(self.f_inputs)

    @property
    def phi_values(self) -> tuple:
        """``phi`` with None read as 0 for every output."""
        return (0.0,) * self.p if self.phi is None else tuple(float(v) for v in self.phi)

    @property
    def gain0_values(self) -> tuple:
        """``(gain_a0, gain_b0)`` with None read as 0 for every output."""
        return tuple((0.0,) * self.p if v is None else tuple(float(x) for x in v)
                     for v in (self.gain_a0, self.gain_b0))

    @property
    def g_input_indices(self) -> tuple:
        return tuple(range(self.p)) if self.g_inputs is None else tuple(self.g_inputs)

    def to_dict(self) -> dict:
        """A plain dict (lists for tuples, no ``None``) that :func:`config_from_dict` reads."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if v is None:
                continue
            out[f.name] = _to_lists(v)
        return out

    def replace(self, **changes) -> ControllerConfig:
        """A copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)


def _to_lists(v):
    if isinstance(v, tuple):
        return [_to_lists(x) for x in v]
    return v


def _to_tuples(v):
    if isinstance(v, list | tuple):
        return tuple(_to_tuples(x) for x in v)
    return v


def _universes(d: dict) -> dict:
    """``state_universe`` / ``s_universe`` (``[[lo, hi], ...]``) -> centre and radius fields."""
    d = dict(d)
    for key, centre, radius in (("state_universe", "state_centre", "state_radius"),
                                ("s_universe", "s_centre", "s_radius")):
        if key not in d:
            continue
        if centre in d or radius in d:
            raise ValueError(f"{key}: give either {key} or {centre}/{radius}, not both")
        u = d.pop(key)
        ok = isinstance(u, list | tuple) and len(u) > 0 and all(
            isinstance(b, list | tuple) and len(b) == 2
            and all(isinstance(x, int | float) and math.isfinite(x) for x in b) and b[0] < b[1]
            for b in u)
        if not ok:
            raise ValueError(f"{key}: expected a list of [lo, hi] pairs with lo < hi, got {u!r}")
        d[centre] = [(lo + hi) / 2 for lo, hi in u]
        d[radius] = [(hi - lo) / 2 for lo, hi in u]
    return d


def config_from_dict(d: dict) -> ControllerConfig:
    """Build a config from a plain dict (e.g. a TOML table); unknown keys raise ValueError.

    ``k`` defaults to ``p`` when ``p`` is given without it (square systems); the universes
    may be given as ``state_universe`` / ``s_universe`` lists of ``[lo, hi]``.

    ``preset`` (one of :data:`PAPER_RUN_NAMES` + :data:`PRESET_NAMES`, or their FMU names
    without dashes, e.g. ``"IT2AFSTCsmooth"``) takes that configuration as the base and the
    other keys override its fields; ``sizing`` (a table, :data:`~fmu_controller.sizing.SIZING_KEYS`)
    sets fields by the sizing rules of :mod:`fmu_controller.sizing` from what the user states.
    A field given and sized at once is refused.
    """
    names = {f.name for f in dataclasses.fields(ControllerConfig)}
    extra = {"state_universe", "s_universe", "preset", "sizing"}
    unknown = sorted(set(d) - names - extra)
    if unknown:
        raise ValueError(f"controller config: unknown field(s) {unknown}; allowed: "
                         f"{sorted(names | extra)}")
    d = _universes(d)
    base: dict = {}
    if "preset" in d:
        base = paper_config(preset_name(d["preset"])).to_dict()
        d = {k: v for k, v in d.items() if k != "preset"}
    k_default = "k" not in d and "p" in d
    if k_default:
        d["k"] = d["p"]
    if "sizing" in d:
        d = _apply_sizing(base, d)
    merged = {**base, **d}
    try:
        return ControllerConfig(**{k: _to_tuples(v) for k, v in merged.items()})
    except ValueError as exc:
        hint = _preset_hint(base, d, merged) if base else ""
        if k_default:
            raise ValueError(f"{exc} (k was not given: it defaults to p = {d['p']}){hint}"
                             ) from None
        if hint:
            raise ValueError(f"{exc}{hint}") from None
        raise


def preset_name(name: object) -> str:
    """The configuration name of a preset given by that name or its FMU name without dashes
    (``"IT2AFSTCsmooth"`` -> ``"IT2-AFSTC-smooth"``); ValueError naming the allowed values."""
    known = PAPER_RUN_NAMES + PRESET_NAMES
    for k in known:
        if name in (k, k.replace("-", "")):
            return k
    raise ValueError(f"preset: expected one of {list(known)} (or the same without dashes, "
                     f"e.g. 'IT2AFSTCsmooth'), got {name!r}")


def _apply_sizing(base: dict, d: dict) -> dict:
    """``d`` without ``sizing``, the fields it sizes added (a field both given and sized is
    refused)."""
    from .sizing import sized_fields

    d = dict(d)
    sizing = d.pop("sizing")
    if not isinstance(sizing, dict):
        raise ValueError(f"sizing: expected a table ([controller.sizing]), got {sizing!r}")
    fields = {**ControllerConfig().to_dict(), **base, **d}
    if "velocity_noise" in sizing and "gamma_b" not in d:
        fields["gamma_b"] = list(ControllerConfig().gamma_b)  # Table 1's noise-free rate
    sized = sized_fields(sizing, fields)
    both = sorted(k for k in sized if k in d and k != "gamma_b")
    if both:
        raise ValueError(f"controller config: field(s) {both} given and sized by "
                         f"[controller.sizing] at once; give one of them")
    d.update(sized)
    return d


def _preset_hint(base: dict, d: dict, merged: dict) -> str:
    """Why a preset's field may not fit: its vectors are sized for its own n, p, k."""
    dims = tuple(merged.get(x) for x in ("n", "p", "k"))
    own = tuple(base[x] for x in ("n", "p", "k"))
    if dims == own:
        return ""
    unused = {"fuzzy_super_twisting": ("alpha", "beta", "mu"),
              "super_twisting": ("gamma_a", "gamma_b", "mu", "gain_a0", "gain_b0"),
              "sign": ("gamma_a", "gamma_b", "alpha", "beta", "phi", "gain_a0", "gain_b0"),
              }.get(merged["reaching"], ())
    kept = sorted(k for k in _DIMENSIONED if k in base and k not in d and k not in unused)
    return (f" (the preset {base['name']!r} is sized for n, p, k = {own}; with n, p, k = "
            f"{dims} give its vector fields too: {kept})")


def paper_config(name: str = "IT2-AFSTC") -> ControllerConfig:
    """The paper's controllers (Table 1; high-gain baselines of Figs 17-22, DESIGN.md section 2).

    ``name`` is one of ``IT2-AFSTC``, ``FSTC``, ``FSMC``, ``FSTC-high``, ``FSMC-high``.
    Table 1's "gamma(1), gamma(2)" are gamma_f; its second "alpha_1" row is alpha_2 = 3.

    Beyond the paper, ``name`` may also be one of :data:`PRESET_NAMES` (issue 13): IT2-AFSTC with
    the options of this project, sized by these rules (``lambda``, the Table 1 rates and the
    rest of the controller unchanged). For another plant a controller TOML names the preset
    (``preset = "NAME"``) and states the plant in ``[controller.sizing]``; the rules are then
    applied by :func:`fmu_controller.sizing.sized_fields`:

    ``IT2-AFSTC-smooth`` (tracks like IT2-AFSTC, control as smooth as FSTC's)
        * ``s_radius_i = lambda_min * e_band``: the gain systems resolve the sign of ``s`` at the
          error band to hold (``e_band = 0.01`` rad here, ``lambda_min = 5``: 0.05). The paper's
          universe 1 cannot tell the sign of ``s`` at ``|s| ~ 0.05`` and limit-cycles.
        * ``phi_i = 20 s_radius_i`` (1.0): wider than the steady-state excursion of ``s``, so
          ``z`` integrates ``s / phi`` (a PI action) rather than a triangle wave of ``sign(s)``.
        * ``gamma_a`` at 1/4 of Table 1: the integral gain settles instead of growing.
        * ``velocity = "lowpass"``, ``vel_tau = 1 / (16 lambda_max)`` rounded (0.01 s): the
          cut-off (16 Hz) is 15x the sliding-surface bandwidth ``lambda_max / 2 pi`` (1 Hz), so
          the lag is negligible for the loop, and above the 10 Hz of the chattering index, where
          it removes the sampled noise.
    ``IT2-AFSTC-smooth-noise`` (for a velocity noise of about 1e-3 rad/s std)
        * as ``-smooth``, with ``gamma_a = 0`` (no integral term: the integrator only feeds the
          noise's low frequencies to ``u``) and ``gamma_b`` at 1/4 of Table 1: the learned
          ``b_i`` settle about 4x lower, and the noise passed to ``u`` scales with
          ``b_i / s_radius_i``. For a noise of std ``sigma_v``, scale ``gamma_b`` by about
          ``2.5e-4 / sigma_v`` (capped at 1).
    ``IT2-AFSTC-robust-G`` (for a poor initial G-hat)
        * as ``-smooth`` without the low-pass (the measured velocity), with ``gamma_g`` 1000x
          Table 1's, so G-hat moves from a wrong guess within seconds (eq. 13 unchanged), and
          the projection ``g_floor = 0.5``: below the smallest ``|G_ii|`` the plant can have
          (here ``M^-1`` has diagonal entries >= 1 over the masses of section 5.2, >= 0.67 over
          the widened-uncertainty campaign's), so the
          floor never excludes the true input gains' scale while ``sigma_min(G-hat) >=
          g_floor / sqrt(p)`` keeps ``G-hat^-1`` bounded. Measured: bounded from 0.05x to 100x
          the paper's G-hat(0) on the paper's plant, but the fast G-hat learning loses 7 of the
          30 draws of the widened-uncertainty campaign and amplifies velocity noise: use it for
          a poor guess on a plant whose uncertainty is the paper's, with a clean velocity.
    """
    if name == "IT2-AFSTC":
        return ControllerConfig()
    if name in PRESET_NAMES:
        return _preset(name)
    if name in ("FSTC", "FSTC-high"):
        high = name.endswith("high")
        return ControllerConfig(
            name=name, reaching="super_twisting", fuzzy="t1",
            gamma_f=(225.0, 230.0), gamma_g=((0.006, 0.002), (0.001, 0.004)),
            alpha=(7.0, 8.0) if high else (2.0, 3.0), beta=(12.0, 15.0) if high else (6.0, 7.0),
        )
    if name in ("FSMC", "FSMC-high"):
        high = name.endswith("high")
        return ControllerConfig(
            name=name, reaching="sign", fuzzy="t1",
            gamma_f=(220.0, 227.0), gamma_g=((0.005, 0.002), (0.001, 0.003)),
            mu=(5.0, 7.0) if high else (2.5, 2.2),
        )
    raise ValueError(f"name: expected one of {PAPER_RUN_NAMES + PRESET_NAMES}, got {name!r}")


def _preset(name: str) -> ControllerConfig:
    """The presets of :data:`PRESET_NAMES` (sizing rules in :func:`paper_config`)."""
    base = ControllerConfig()
    smooth = base.replace(
        name=name, s_radius=(0.05, 0.05), phi=(1.0, 1.0),
        gamma_a=tuple(g / 4 for g in base.gamma_a), velocity="lowpass", vel_tau=0.01)
    if name == "IT2-AFSTC-smooth":
        return smooth
    if name == "IT2-AFSTC-smooth-noise":
        return smooth.replace(gamma_a=(0.0, 0.0), gamma_b=tuple(g / 4 for g in base.gamma_b))
    return smooth.replace(  # IT2-AFSTC-robust-G
        velocity="measured", g_floor=0.5,
        gamma_g=tuple(tuple(1000.0 * g for g in row) for row in base.gamma_g))


def _validate(c: ControllerConfig) -> None:
    def fail(fld: str, expected: str) -> None:
        raise ValueError(f"{fld}: expected {expected}, got {getattr(c, fld)!r}")

    for fld in ("n", "p", "k", "n_sets"):
        v = getattr(c, fld)
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            fail(fld, "an integer >= 1")
    if c.k < c.p:
        raise ValueError(f"k: expected k >= p (inputs >= outputs), got k={c.k}, p={c.p}")
    if c.reaching not in REACHING_LAWS:
        fail("reaching", f"one of {REACHING_LAWS}")
    if c.fuzzy not in FUZZY_KINDS:
        fail("fuzzy", f"one of {FUZZY_KINDS}")
    if c.mf not in MF_FAMILIES:
        fail("mf", f"one of {MF_FAMILIES}")
    if c.on_invalid not in ("raise", "hold"):
        fail("on_invalid", "'raise' or 'hold'")
    from .type_reduction import METHODS

    if c.type_reduction not in METHODS:
        fail("type_reduction", f"one of {METHODS}")

    def vector(fld: str, length: int, positive: bool, strict: bool = True) -> None:
        v = getattr(c, fld)
        if not isinstance(v, tuple) or len(v) != length:
            fail(fld, f"{length} values")
        for x in v:
            if not isinstance(x, int | float) or not math.isfinite(x):
                fail(fld, f"{length} finite numbers")
            if positive and (x <= 0 if strict else x < 0):
                fail(fld, f"{length} numbers {'>' if strict else '>='} 0")

    def matrix(fld: str, positive: bool, strict: bool = True) -> None:
        v = getattr(c, fld)
        ok = isinstance(v, tuple) and len(v) == c.p and all(
            isinstance(r, tuple) and len(r) == c.k for r in v)
        if not ok:
            fail(fld, f"a {c.p} x {c.k} matrix (nested lists)")
        for r in v:
            for x in r:
                if not isinstance(x, int | float) or not math.isfinite(x):
                    fail(fld, "finite numbers")
                if positive and (x <= 0 if strict else x < 0):
                    fail(fld, f"numbers {'>' if strict else '>='} 0")

    vector("lam", c.p, True)
    # a zero rate means "do not adapt this estimate" (theta' = 0 in eqs 13 and 24; the FMU
    # parameters and the native C accept 0 as well)
    vector("gamma_f", c.p, True, strict=False)
    matrix("gamma_g", True, strict=False)
    # the gains of the other reaching laws are not used, so not checked against p
    if c.reaching == "fuzzy_super_twisting":
        vector("gamma_a", c.p, True, strict=False)
        if c.phi is not None:
            vector("phi", c.p, True, strict=False)
        vector("gamma_b", c.p, True, strict=False)
        for fld in ("gain_a0", "gain_b0"):
            if getattr(c, fld) is not None:
                vector(fld, c.p, True, strict=False)
    elif c.reaching == "super_twisting":
        vector("alpha", c.p, True, strict=False)
        vector("beta", c.p, True, strict=False)
    else:
        vector("mu", c.p, True, strict=False)
    matrix("g_hat0", False)
    vector("state_radius", c.n * c.p, True)
    vector("s_radius", c.p, True)
    if c.state_centre is not None:
        vector("state_centre", c.n * c.p, False)
    if c.s_centre is not None:
        vector("s_centre", c.p, False)
    if not (isinstance(c.fou, tuple) and len(c.fou) == 2 and 0 < c.fou[0] <= c.fou[1]):
        fail("fou", "(lower, upper) with 0 < lower <= upper")
    if not c.t1_width > 0:
        fail("t1_width", "a number > 0")
    if not (math.isfinite(c.leakage) and c.leakage >= 0):
        fail("leakage", "a number >= 0")
    if not (math.isfinite(c.dead_zone) and c.dead_zone >= 0):
        fail("dead_zone", "a number >= 0")
    if c.reaching == "super_twisting" and c.phi is not None:
        vector("phi", c.p, True, strict=False)
    if not (isinstance(c.g_floor, int | float) and math.isfinite(c.g_floor) and c.g_floor >= 0):
        fail("g_floor", "a number >= 0")
    if c.g_floor > 0 and any(c.g_hat0[i][i] == 0 for i in range(c.p)):
        raise ValueError(f"g_floor: a projection keeping the sign of G-hat's diagonal needs a "
                         f"non-zero diagonal of g_hat0, got g_hat0={c.g_hat0!r}")
    if c.velocity not in VELOCITY_SOURCES:
        fail("velocity", f"one of {VELOCITY_SOURCES}")
    if c.velocity != "measured" and c.n != 2:
        raise ValueError(f"velocity: {c.velocity!r} estimates x' from x and needs n = 2, "
                         f"got n={c.n}")
    for fld in ("diff_lipschitz", "vel_tau"):
        v = getattr(c, fld)
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            fail(fld, "a number > 0")
    if not (isinstance(c.err_tau, int | float) and math.isfinite(c.err_tau) and c.err_tau >= 0):
        fail("err_tau", "a number >= 0")
    for fld in ("theta_bound", "u_max"):
        v = getattr(c, fld)
        if v is not None and not (math.isfinite(v) and v > 0):
            fail(fld, "None or a number > 0")
    for fld, idx in (("f_inputs", c.f_inputs), ("g_inputs", c.g_inputs)):
        if idx is None:
            continue
        if not isinstance(idx, tuple) or len(idx) == 0 or any(
                not isinstance(i, int) or not 0 <= i < c.n * c.p for i in idx):
            fail(fld, f"a non-empty list of state indices in [0, {c.n * c.p - 1}]")
        if len(set(idx)) != len(idx):
            fail(fld, "distinct state indices")

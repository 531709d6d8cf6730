"""Two-link robot arm of the paper (section 5.1, eqs 30-32) and a fixed-step RK4 simulator.

Model (eq. 30)::

    M(q) q'' + C(q, q') q' + G_r(q) = u + d

with point masses ``m1``, ``m2`` at the link ends and *absolute* angles measured from the upward
vertical (``q = 0`` is the upright posture):

* ``M = [[(m1 + m2) l1^2, M'], [M', m2 l2^2]]``, ``M' = m2 l1 l2 cos(q1 - q2)``
  (printed as ``m2 l1 l2 (sin q1 sin q2 + cos q1 cos q2)``),
* ``C' = m2 l1 l2 sin(q2 - q1)`` (printed as ``m2 l1 l2 (cos q1 sin q2 - sin q1 cos q2)``),
* ``coriolis="lagrange"`` (default): ``C = C' [[0, -q2'], [+q1', 0]]``, the matrix that the
  Lagrange equations of the point-mass model give; the unforced model conserves energy.
* ``coriolis="paper"``: ``C = C' [[0, -q2'], [-q1', 0]]``, the matrix as printed after eq. 30.
  It is not the Lagrangian one (entry (2,1) has the wrong sign), so the unforced printed model
  does not conserve energy; offered to reproduce the paper's experiment (DESIGN.md section 2).
* ``G_r = [-(m1 + m2) l1 g sin q1, -m2 l2 g sin q2]`` (as printed),
* mass variation (section 5.2): ``m1(t) = m1 + dm1 sin(mass_freq t)``, ``m2(t)`` likewise,
  applied quasi-statically (no dM/dt term, as in the paper),
* disturbance torque (section 5.2, the bracket of ``Delta = (M + Delta M)^-1 d``):
  ``d_i = d_amp_i sin(d_freq t) + d_vel_i sin(q_i') + d_pos_i q_i``, added to ``u``.

The state is ``x = [q1, q2, q1', q2']`` (eq. 31). All 2x2 algebra is written in closed-form
scalar Python (the math module), which is several times faster than numpy for this size.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "CORIOLIS_FORMS",
    "INTEGRATORS",
    "ArmParams",
    "ArmSimulator",
    "arm_energy",
    "arm_mass_matrix",
    "arm_rhs",
]

#: Allowed values of :attr:`ArmParams.coriolis`.
CORIOLIS_FORMS = ("lagrange", "paper")

_sin = math.sin
_cos = math.cos


def finite_float(name: str, value: Any) -> float:
    """``float(value)``, or ValueError naming ``name`` when it is not a finite real."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a finite real number, got {value!r}") from exc
    if not math.isfinite(v):
        raise ValueError(f"{name} must be a finite real number, got {value!r}")
    return v


def _pair(name: str, value: Any) -> tuple[float, float]:
    try:
        seq = tuple(value)
    except TypeError as exc:
        raise ValueError(f"{name} must be a pair of finite reals (2,), got {value!r}") from exc
    if len(seq) != 2:
        raise ValueError(f"{name} must be a pair of finite reals (2,), got {value!r}")
    return (finite_float(f"{name}[1]", seq[0]), finite_float(f"{name}[2]", seq[1]))


@dataclass(frozen=True)
class ArmParams:
    """Physical parameters of the two-link arm (paper section 5.2 defaults).

    Parameters
    ----------
    l1, l2 : float
        Link lengths (m), > 0.
    m1, m2 : float
        Nominal point masses at the link ends (kg), > 0.
    g : float
        Gravity acceleration (m/s^2), finite (0 allowed).
    mass_variation : bool
        Apply ``m_i(t) = m_i + dm_i sin(mass_freq t)``.
    dm1, dm2 : float
        Mass variation amplitudes (kg); ``|dm_i| < m_i`` so the masses stay positive.
    mass_freq : float
        Angular frequency of the mass variation (rad/s).
    disturbance : bool
        Add the disturbance torque ``d`` to ``u``.
    d_amp : (2,) float
        Amplitudes of the time-sinusoidal part ``d_amp_i sin(d_freq t)`` (N.m).
    d_freq : float
        Angular frequency of the disturbance (rad/s).
    d_vel : (2,) float
        Coefficients of ``sin(q_i')`` (N.m).
    d_pos : (2,) float
        Coefficients of ``q_i`` (N.m/rad).
    coriolis : {"lagrange", "paper"}
        Coriolis/centripetal matrix form, see the module docstring.
    """

    l1: float = 0.5
    l2: float = 0.5
    m1: float = 2.0
    m2: float = 1.0
    g: float = 9.8
    mass_variation: bool = True
    dm1: float = 0.5
    dm2: float = 0.4
    mass_freq: float = 1.0
    disturbance: bool = True
    d_amp: tuple[float, float] = (0.6, 0.5)
    d_freq: float = 2.0
    d_vel: tuple[float, float] = (0.4, 0.4)
    d_pos: tuple[float, float] = (0.2, 0.2)
    coriolis: str = "lagrange"
    # Packed constants for the fast right-hand side (derived, not a parameter).
    _k: tuple = field(init=False, repr=False, compare=False, default=())

    def __post_init__(self) -> None:
        for name in ("l1", "l2", "m1", "m2"):
            v = finite_float(name, getattr(self, name))
            if v <= 0.0:
                raise ValueError(f"{name} must be > 0 (range (0, inf)), got {v!r}")
            object.__setattr__(self, name, v)
        for name in ("g", "dm1", "dm2", "mass_freq", "d_freq"):
            object.__setattr__(self, name, finite_float(name, getattr(self, name)))
        for name in ("d_amp", "d_vel", "d_pos"):
            object.__setattr__(self, name, _pair(name, getattr(self, name)))
        for name in ("mass_variation", "disturbance"):
            v = getattr(self, name)
            if not isinstance(v, (bool, np.bool_)) and v not in (0, 1):
                raise ValueError(f"{name} must be a bool (True/False), got {v!r}")
            object.__setattr__(self, name, bool(v))
        if self.coriolis not in CORIOLIS_FORMS:
            raise ValueError(
                f"coriolis must be one of {CORIOLIS_FORMS}, got {self.coriolis!r}"
            )
        if self.mass_variation:
            if abs(self.dm1) >= self.m1:
                raise ValueError(
                    f"dm1 must satisfy |dm1| < m1 = {self.m1} (range (-m1, m1)), got {self.dm1}"
                )
            if abs(self.dm2) >= self.m2:
                raise ValueError(
                    f"dm2 must satisfy |dm2| < m2 = {self.m2} (range (-m2, m2)), got {self.dm2}"
                )
        mv = self.mass_variation
        dist = self.disturbance
        k = (
            self.l1,
            self.l2,
            self.m1,
            self.m2,
            self.g,
            self.dm1 if mv else 0.0,
            self.dm2 if mv else 0.0,
            self.mass_freq,
            mv,
            dist,
            self.d_amp[0] if dist else 0.0,
            self.d_amp[1] if dist else 0.0,
            self.d_freq,
            self.d_vel[0] if dist else 0.0,
            self.d_vel[1] if dist else 0.0,
            self.d_pos[0] if dist else 0.0,
            self.d_pos[1] if dist else 0.0,
            1.0 if self.coriolis == "lagrange" else -1.0,
        )
        object.__setattr__(self, "_k", k)

    def masses(self, t: float) -> tuple[float, float]:
        """Masses ``(m1(t), m2(t))`` including the variation of section 5.2."""
        if self.mass_variation:
            s = _sin(self.mass_freq * t)
            return self.m1 + self.dm1 * s, self.m2 + self.dm2 * s
        return self.m1, self.m2

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dict of the parameters (tuples become lists)."""
        d = asdict(self)
        d.pop("_k", None)
        for name in ("d_amp", "d_vel", "d_pos"):
            d[name] = list(d[name])
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ArmParams:
        """Inverse of :meth:`to_dict`; unknown keys raise ValueError."""
        allowed = {f for f in cls.__dataclass_fields__ if not f.startswith("_")}
        unknown = set(d) - allowed
        if unknown:
            raise ValueError(f"unknown ArmParams keys {sorted(unknown)}; allowed {sorted(allowed)}")
        return cls(**d)


def _rhs(t: float, q1: float, q2: float, w1: float, w2: float, u1: float, u2: float, k: tuple):
    """Closed-form scalar right-hand side of eqs 30-31; returns (dq1, dq2, ddq1, ddq2)."""
    (l1, l2, m1, m2, g, dm1, dm2, mf, mv, dist, da1, da2, df, dv1, dv2, dp1, dp2, csgn) = k
    if mv:
        sm = _sin(mf * t)
        m1 = m1 + dm1 * sm
        m2 = m2 + dm2 * sm
    s1 = _sin(q1)
    c1 = _cos(q1)
    s2 = _sin(q2)
    c2 = _cos(q2)
    m2l1l2 = m2 * l1 * l2
    mp = m2l1l2 * (s1 * s2 + c1 * c2)  # M' = m2 l1 l2 cos(q1 - q2)
    cp = m2l1l2 * (c1 * s2 - s1 * c2)  # C' = m2 l1 l2 sin(q2 - q1)
    # tau = u + d - C q' - G_r
    #   C q' = C' [-q2'^2, csgn q1'^2],  G_r = [-(m1+m2) l1 g s1, -m2 l2 g s2]
    if dist:
        sd = _sin(df * t)
        u1 = u1 + da1 * sd + dv1 * _sin(w1) + dp1 * q1
        u2 = u2 + da2 * sd + dv2 * _sin(w2) + dp2 * q2
    tau1 = u1 + cp * w2 * w2 + (m1 + m2) * l1 * g * s1
    tau2 = u2 - csgn * cp * w1 * w1 + m2 * l2 * g * s2
    a = (m1 + m2) * l1 * l1
    dd = m2 * l2 * l2
    det = a * dd - mp * mp
    return (
        w1,
        w2,
        (dd * tau1 - mp * tau2) / det,
        (a * tau2 - mp * tau1) / det,
    )


def _as_vector(name: str, value: Any, n: int) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an array of {n} finite reals, got {value!r}") from exc
    if arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def arm_rhs(t: float, x: Sequence[float], u: Sequence[float], params: ArmParams) -> np.ndarray:
    """State derivative of the arm, eqs 30-31: ``x' = [q', M^-1 (u + d - C q' - G_r)]``.

    Parameters
    ----------
    t : float
        Time (s); enters through the mass variation and the disturbance.
    x : (4,) array_like
        State ``[q1, q2, q1', q2']`` (rad, rad/s).
    u : (2,) array_like
        Joint torques (N.m).
    params : ArmParams
        Arm parameters.

    Returns
    -------
    numpy.ndarray, shape (4,)
        ``[q1', q2', q1'', q2'']``.

    Raises
    ------
    ValueError
        Wrong shape or non-finite ``t``, ``x`` or ``u``; ``params`` not an ArmParams.
    """
    if not isinstance(params, ArmParams):
        raise ValueError(f"params must be an ArmParams, got {type(params).__name__}")
    tt = finite_float("t", t)
    xv = _as_vector("x", x, 4)
    uv = _as_vector("u", u, 2)
    return np.array(
        _rhs(tt, float(xv[0]), float(xv[1]), float(xv[2]), float(xv[3]), float(uv[0]),
             float(uv[1]), params._k)
    )


def arm_mass_matrix(t: float, q: Sequence[float], params: ArmParams) -> np.ndarray:
    """Inertia matrix ``M(q)`` of eq. 30 at time ``t`` (with the mass variation), shape (2, 2)."""
    qv = _as_vector("q", q, 2)
    m1, m2 = params.masses(finite_float("t", t))
    mp = m2 * params.l1 * params.l2 * math.cos(qv[0] - qv[1])
    return np.array([[(m1 + m2) * params.l1**2, mp], [mp, m2 * params.l2**2]])


def arm_energy(t: float, x: Sequence[float], params: ArmParams) -> float:
    """Mechanical energy ``T + V`` (J) of the point-mass arm at time ``t``.

    ``T = 1/2 q'^T M(q) q'`` and ``V = (m1 + m2) g l1 cos q1 + m2 g l2 cos q2`` (angles from the
    upward vertical, potential zero at the shoulder height), whose gradient is ``G_r``.
    The masses include the variation when ``params.mass_variation`` is on.
    """
    if not isinstance(params, ArmParams):
        raise ValueError(f"params must be an ArmParams, got {type(params).__name__}")
    xv = _as_vector("x", x, 4)
    m1, m2 = params.masses(finite_float("t", t))
    q1, q2, w1, w2 = (float(v) for v in xv)
    l1, l2, g = params.l1, params.l2, params.g
    kin = 0.5 * (
        (m1 + m2) * l1 * l1 * w1 * w1
        + 2.0 * m2 * l1 * l2 * math.cos(q1 - q2) * w1 * w2
        + m2 * l2 * l2 * w2 * w2
    )
    pot = (m1 + m2) * g * l1 * math.cos(q1) + m2 * g * l2 * math.cos(q2)
    return kin + pot


def _rk4(t: float, h: float, n: int, x: tuple, u1: float, u2: float, k: tuple) -> tuple:
    """``n`` classical RK4 steps of size ``h / n`` from ``(t, x)`` with ``u`` held."""
    dt = h / n
    half = 0.5 * dt
    sixth = dt / 6.0
    q1, q2, w1, w2 = x
    f = _rhs
    for i in range(n):
        ti = t + i * dt  # computed, never accumulated
        th = ti + half
        a1, a2, a3, a4 = f(ti, q1, q2, w1, w2, u1, u2, k)
        b1, b2, b3, b4 = f(th, q1 + half * a1, q2 + half * a2, w1 + half * a3, w2 + half * a4,
                           u1, u2, k)
        c1, c2, c3, c4 = f(th, q1 + half * b1, q2 + half * b2, w1 + half * b3, w2 + half * b4,
                           u1, u2, k)
        d1, d2, d3, d4 = f(ti + dt, q1 + dt * c1, q2 + dt * c2, w1 + dt * c3, w2 + dt * c4,
                           u1, u2, k)
        q1 += sixth * (a1 + 2.0 * (b1 + c1) + d1)
        q2 += sixth * (a2 + 2.0 * (b2 + c2) + d2)
        w1 += sixth * (a3 + 2.0 * (b3 + c3) + d3)
        w2 += sixth * (a4 + 2.0 * (b4 + c4) + d4)
    return (q1, q2, w1, w2)


# Dormand & Prince (1980), the 5th-order solution of their 5(4) pair (the tableau of scipy's
# RK45): nodes c_s, coefficients a_sj, weights b_s (b_2 = 0).
_C2, _C3, _C4, _C5 = 1 / 5, 3 / 10, 4 / 5, 8 / 9
_A21 = 1 / 5
_A31, _A32 = 3 / 40, 9 / 40
_A41, _A42, _A43 = 44 / 45, -56 / 15, 32 / 9
_A51, _A52, _A53, _A54 = 19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729
_A61, _A62, _A63, _A64, _A65 = 9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656
_B1, _B3, _B4, _B5, _B6 = 35 / 384, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84


def _dp5(t: float, h: float, n: int, x: tuple, u1: float, u2: float, k: tuple) -> tuple:
    """``n`` fixed Dormand-Prince 5th-order steps of size ``h / n`` from ``(t, x)``, ``u`` held.

    Six right-hand sides per step (the stages written out, as in :func:`_rk4`). At one step per
    1 ms period it lands within 2.2e-15 rad of RK4 at 1e-5 s per period on the paper run, as
    close as RK4 at 1e-4 s (40 right-hand sides) gets (tests/test_plant_arm.py).
    """
    dt = h / n
    f = _rhs
    q1, q2, w1, w2 = x
    for i in range(n):
        ti = t + i * dt  # computed, never accumulated
        a1, a2, a3, a4 = f(ti, q1, q2, w1, w2, u1, u2, k)
        d = dt * _A21
        b1, b2, b3, b4 = f(ti + _C2 * dt, q1 + d * a1, q2 + d * a2, w1 + d * a3, w2 + d * a4,
                           u1, u2, k)
        e1, e2 = dt * _A31, dt * _A32
        c1, c2, c3, c4 = f(ti + _C3 * dt, q1 + e1 * a1 + e2 * b1, q2 + e1 * a2 + e2 * b2,
                           w1 + e1 * a3 + e2 * b3, w2 + e1 * a4 + e2 * b4, u1, u2, k)
        e1, e2, e3 = dt * _A41, dt * _A42, dt * _A43
        d1, d2, d3, d4 = f(ti + _C4 * dt, q1 + e1 * a1 + e2 * b1 + e3 * c1,
                           q2 + e1 * a2 + e2 * b2 + e3 * c2, w1 + e1 * a3 + e2 * b3 + e3 * c3,
                           w2 + e1 * a4 + e2 * b4 + e3 * c4, u1, u2, k)
        e1, e2, e3, e4 = dt * _A51, dt * _A52, dt * _A53, dt * _A54
        g1, g2, g3, g4 = f(ti + _C5 * dt, q1 + e1 * a1 + e2 * b1 + e3 * c1 + e4 * d1,
                           q2 + e1 * a2 + e2 * b2 + e3 * c2 + e4 * d2,
                           w1 + e1 * a3 + e2 * b3 + e3 * c3 + e4 * d3,
                           w2 + e1 * a4 + e2 * b4 + e3 * c4 + e4 * d4, u1, u2, k)
        e1, e2, e3, e4, e5 = dt * _A61, dt * _A62, dt * _A63, dt * _A64, dt * _A65
        r1, r2, r3, r4 = f(ti + dt, q1 + e1 * a1 + e2 * b1 + e3 * c1 + e4 * d1 + e5 * g1,
                           q2 + e1 * a2 + e2 * b2 + e3 * c2 + e4 * d2 + e5 * g2,
                           w1 + e1 * a3 + e2 * b3 + e3 * c3 + e4 * d3 + e5 * g3,
                           w2 + e1 * a4 + e2 * b4 + e3 * c4 + e4 * d4 + e5 * g4, u1, u2, k)
        q1 += dt * (_B1 * a1 + _B3 * c1 + _B4 * d1 + _B5 * g1 + _B6 * r1)
        q2 += dt * (_B1 * a2 + _B3 * c2 + _B4 * d2 + _B5 * g2 + _B6 * r2)
        w1 += dt * (_B1 * a3 + _B3 * c3 + _B4 * d3 + _B5 * g3 + _B6 * r3)
        w2 += dt * (_B1 * a4 + _B3 * c4 + _B4 * d4 + _B5 * g4 + _B6 * r4)
    return (q1, q2, w1, w2)


#: Integrators of :class:`ArmSimulator`: name -> (step function, default largest step in s).
INTEGRATORS = {"dp5": (_dp5, 1e-3), "rk4": (_rk4, 1e-4)}


class ArmSimulator:
    """Fixed-step simulator of the arm with internal sub-steps (DESIGN.md section 2).

    Parameters
    ----------
    params : ArmParams, optional
        Arm parameters (default: the paper's, Lagrangian Coriolis form).
    x0 : (4,) array_like
        Initial state ``[q1, q2, q1', q2']``; paper: ``[1.2, 0.4, 0, 0]``.
    substep : float, optional
        Largest internal step (s), > 0; default that of the integrator (1e-3 s for ``"dp5"``,
        1e-4 s for ``"rk4"``).
    t0 : float
        Initial time (s).
    integrator : ``"dp5"`` or ``"rk4"``
        Fixed-step Dormand-Prince 5th order (default) or classical RK4. DESIGN.md fixes RK4 at
        1e-4 s and allows a faster integrator that is at least as accurate: DP5 at 1e-3 s (one
        step per 1 ms period) is, per period, within 2.2e-15 rad of RK4 at 1e-5 s against
        RK4 at 1e-4 s's 2.4e-15, with 6 instead of 40 right-hand sides.

    Notes
    -----
    :meth:`advance` integrates ``[t, t + h]`` with ``u`` held (zero-order hold) in
    ``ceil(h / substep - 1e-9)`` equal sub-steps; sub-step times are ``t + i h / n``.
    """

    def __init__(
        self,
        params: ArmParams | None = None,
        x0: Sequence[float] = (1.2, 0.4, 0.0, 0.0),
        substep: float | None = None,
        t0: float = 0.0,
        integrator: str = "dp5",
    ) -> None:
        if params is None:
            params = ArmParams()
        if not isinstance(params, ArmParams):
            raise ValueError(f"params must be an ArmParams, got {type(params).__name__}")
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {sorted(INTEGRATORS)}, got "
                             f"{integrator!r}")
        self.integrator = integrator
        self._step, default_step = INTEGRATORS[integrator]
        if substep is None:
            substep = default_step
        sub = finite_float("substep", substep)
        if sub <= 0.0:
            raise ValueError(f"substep must be > 0 (range (0, inf)), got {substep!r}")
        self.params = params
        self.substep = sub
        self.x0 = _as_vector("x0", x0, 4).copy()
        self.t0 = finite_float("t0", t0)
        self._x = tuple(float(v) for v in self.x0)
        self.t = self.t0

    @property
    def x(self) -> np.ndarray:
        """Current state ``[q1, q2, q1', q2']`` (a new array)."""
        return np.array(self._x)

    def n_substeps(self, h: float) -> int:
        """Number of equal RK4 sub-steps used for an interval of length ``h``."""
        return max(1, math.ceil(h / self.substep - 1e-9))

    def advance(self, t: float, h: float, u: Sequence[float]) -> np.ndarray:
        """Integrate from ``t`` to ``t + h`` with ``u`` held; return the new state (a copy).

        See :meth:`advance_values`, which this wraps into an array.
        """
        return np.array(self.advance_values(t, h, u))

    def advance_values(self, t: float, h: float, u: Sequence[float]) -> tuple:
        """Integrate from ``t`` to ``t + h`` with ``u`` held; return the new state as a tuple.

        Parameters
        ----------
        t : float
            Start of the interval (s), normally the current communication point.
        h : float
            Interval length (s), > 0.
        u : (2,) array_like
            Joint torques (N.m), finite.

        Raises
        ------
        ValueError
            Non-finite ``t``, ``h <= 0``, wrong shape or non-finite ``u``, or the integration
            diverged (a non-finite state: the message says "diverged"). The state is unchanged.
        """
        tt = finite_float("t", t)
        hh = finite_float("h", h)
        if hh <= 0.0:
            raise ValueError(f"h must be > 0 (range (0, inf)), got {h!r}")
        try:
            if len(u) != 2:
                raise ValueError(f"u must have shape (2,), got length {len(u)}")
            u1 = float(u[0])
            u2 = float(u[1])
        except (TypeError, IndexError) as exc:
            raise ValueError(f"u must be an array of 2 finite reals, got {u!r}") from exc
        if not (math.isfinite(u1) and math.isfinite(u2)):
            raise ValueError(f"u must be finite, got [{u1}, {u2}]")
        try:
            x = self._step(tt, hh, self.n_substeps(hh), self._x, u1, u2, self.params._k)
        except (ValueError, OverflowError, ZeroDivisionError) as exc:  # sin(inf), ...
            raise ValueError(
                f"the arm state diverged (non-finite) in [{tt!r}, {tt + hh!r}] with u = "
                f"[{u1!r}, {u2!r}] from x = {list(self._x)} ({exc})"
            ) from exc
        if not all(math.isfinite(v) for v in x):
            raise ValueError(
                f"the arm state diverged (non-finite) in [{tt!r}, {tt + hh!r}] with u = "
                f"[{u1!r}, {u2!r}] from x = {list(self._x)}: reached {list(x)}"
            )
        self._x = x
        self.t = tt + hh
        return x

    def get_state(self) -> dict[str, Any]:
        """JSON-safe snapshot: ``{"t": float, "x": [4 floats]}``."""
        return {"t": float(self.t), "x": [float(v) for v in self._x]}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a snapshot of :meth:`get_state` (validated; copies the values)."""
        if not isinstance(state, dict) or "t" not in state or "x" not in state:
            raise ValueError("state must be a dict with keys 't' and 'x'")
        t = finite_float("state['t']", state["t"])
        x = _as_vector("state['x']", state["x"], 4)
        self._x = tuple(float(v) for v in x)
        self.t = t

    def reset(self, x0: Sequence[float] | None = None, t0: float | None = None) -> None:
        """Return to the initial state (optionally a new ``x0`` / ``t0``)."""
        if x0 is not None:
            self.x0 = _as_vector("x0", x0, 4).copy()
        if t0 is not None:
            self.t0 = finite_float("t0", t0)
        self._x = tuple(float(v) for v in self.x0)
        self.t = self.t0

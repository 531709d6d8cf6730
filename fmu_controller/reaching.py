"""Reaching laws ``u_ST``: what the three controllers do differently.

``u = G-hat^+ (x_d^(n) - F-hat + delta - u_ST)`` (eqs 11, 23, 34, 35), with ``z_i`` the signed
integral of ``sign(s_i)`` (DESIGN.md: the paper's "reaching time" ``t_i^r`` cannot be computed
causally; ``z_i = integral_0^t sign(s_i) dt`` replaces ``integral_0^{t_i^r} sign(s_i) dt``).

* :class:`FuzzySuperTwisting` (IT2-AFSTC, eqs 21, 24): ``u_a(i) = (xi_a . theta_a) z_i`` and
  ``u_b(i) = (xi_b . theta_b) |s_i|^0.5``, with ``theta_a' = -gamma_a s_i z_i xi_a`` and
  ``theta_b' = -gamma_b s_i |s_i|^0.5 xi_b`` (DESIGN.md: the printed eq. 24 drops ``s_i`` from
  the theta_b law; as printed the loop diverges and the Lyapunov step (26)-(28) needs it).
* :class:`SuperTwisting` (FSTC, eq. 35): ``u_ST = -alpha z - beta |s|^0.5 sign(s)`` (the printed
  formula drops the ``sign(s)`` of the standard super-twisting law).
* :class:`SignLaw` (FSMC, eq. 34): ``u_ST = -mu sign(s)``.

The adaptive gain systems live in the controller's fuzzy bank with F-hat and G-hat; a law only
turns their outputs into ``u_ST`` and says how its parameters adapt.
"""

from __future__ import annotations

import math

import numpy as np

from .bank import BankSystem
from .membership import make_partition

__all__ = ["z_integrand", "ReachingLaw", "FuzzySuperTwisting", "SuperTwisting", "SignLaw",
           "make_reaching_law"]


class ReachingLaw:
    """Base: a law without adaptive parameters.

    A law with adaptive fuzzy gains declares its fuzzy systems (:meth:`systems`); the controller
    evaluates them in its :class:`~fmu_controller.bank.FuzzyBank` together with F-hat and G-hat and
    hands the law their outputs ``y``. The law returns, per row, the factor of its adaptation law
    (``theta' = -gamma * factor * xi``).
    """

    gamma = np.zeros(0)

    def systems(self, s_slot: int) -> list[BankSystem]:
        """The law's fuzzy systems; ``s_slot`` is the bank input index of ``s_1 / s_radius_1``."""
        return []

    def evaluate(self, s: list, z: list, y: list, s_adapt: list) -> tuple[list, list]:
        """``(u_st, factor)`` (lists of ``p`` and of the law's rows) at ``s`` and ``z``.

        ``z = integral sign(s) dt``. All arguments are lists of floats.

        ``y`` holds the outputs of the law's fuzzy systems; ``s_adapt`` is ``s`` with the dead zone
        applied, used in the adaptation laws.
        """
        raise NotImplementedError  # pragma: no cover

    def gains(self, s: list, y: list) -> list:
        """The super-twisting gains ``[a_i, b_i]`` (``p`` pairs) in effect at ``s``."""
        raise NotImplementedError  # pragma: no cover


_NO_FACTOR: list = []


def _sign(v: float) -> float:
    return 1.0 if v > 0 else (-1.0 if v < 0 else 0.0)


def z_integrand(s: list, phi: list) -> list:
    """What ``z_i`` integrates: ``sign(s_i)`` (``phi_i = 0``, as published) or the boundary
    layer ``sat(s_i / phi_i) = min(max(s_i / phi_i, -1), 1)`` (``phi_i > 0``, an option beyond
    the paper). Inside the layer the integral term ``u_a = y_a z`` becomes a PI-like action on
    ``s`` instead of a triangle wave, so the learned integral gain no longer rings at the limit
    cycle of ``sign(s)``."""
    return [_sign(si) if ph == 0 else min(max(si / ph, -1.0), 1.0) for si, ph in zip(s, phi)]


class SuperTwisting(ReachingLaw):
    """Fixed-gain super-twisting law of the FSTC baseline (eq. 35, with ``sign(s)``)."""

    def __init__(self, alpha, beta) -> None:
        self._alpha = [float(a) for a in alpha]
        self._beta = [float(b) for b in beta]
        self._gains = [[a, b] for a, b in zip(self._alpha, self._beta)]

    def evaluate(self, s, z, y, s_adapt):
        return ([-a * zi - b * math.sqrt(abs(si)) * _sign(si)
                 for a, b, zi, si in zip(self._alpha, self._beta, z, s)], _NO_FACTOR)

    def gains(self, s, y):
        return self._gains


class SignLaw(ReachingLaw):
    """Sign reaching law of the FSMC baseline (eq. 34)."""

    def __init__(self, mu) -> None:
        self._mu = [float(m) for m in mu]
        self._gains = [[m, 0.0] for m in self._mu]

    def evaluate(self, s, z, y, s_adapt):
        return [-m * _sign(si) for m, si in zip(self._mu, s)], _NO_FACTOR

    def gains(self, s, y):
        return self._gains


class FuzzySuperTwisting(ReachingLaw):
    """Super-twisting law whose gains are adaptive fuzzy systems of ``s_i`` (eqs 21, 24).

    ``2 p`` single-input systems over ``s_i / s_radius_i`` (so each ``s_i`` has its own universe):
    bank rows ``a_1 .. a_p`` hold ``theta_a(i)``, rows ``b_1 .. b_p`` hold ``theta_b(i)``.
    """

    def __init__(self, gamma_a, gamma_b, n_sets=3, mf="gauss_std", it2=True, fou=(0.3, 0.5),
                 t1_width=0.4, gain0=None) -> None:
        ga, gb = np.asarray(gamma_a, float), np.asarray(gamma_b, float)
        self.p = ga.size
        self.gamma = np.concatenate([ga, gb])
        self.partition = make_partition(mf, 1.0, n_sets, it2=it2, fou=tuple(fou),
                                        t1_width=t1_width)
        self.gain0 = gain0 if gain0 is not None else ((0.0,) * self.p, (0.0,) * self.p)
        # the sets' centres on [-1, 1], as every partition family places them
        self.centres = tuple(np.linspace(-1.0, 1.0, n_sets)) if n_sets > 1 else (0.0,)

    def systems(self, s_slot: int) -> list[BankSystem]:
        """``a[i]`` starts at ``-gain_a0_i`` on every rule, ``b[i]``'s rule ``r`` at
        ``-gain_b0_i c_r`` (``c_r`` its centre on [-1, 1]): ``a_i = gain_a0_i`` and ``b_i``
        near ``gain_b0_i`` away from ``s = 0`` (the paper's start, theta = 0, by default)."""
        a0, b0 = self.gain0
        centres = self.centres
        return ([BankSystem(f"a[{i + 1}]", (s_slot + i,), (self.partition,), 1,
                            (-float(a0[i]) + 0.0,)) for i in range(self.p)]
                + [BankSystem(f"b[{i + 1}]", (s_slot + i,), (self.partition,), 1,
                              tuple(-float(b0[i]) * float(c) + 0.0 for c in centres))
                   for i in range(self.p)])

    def evaluate(self, s, z, y, s_adapt):
        p = self.p
        root = [math.sqrt(abs(si)) for si in s]
        u = [ya * zi + yb * ri for ya, yb, zi, ri in zip(y[:p], y[p:], z, root)]
        return u, [sa * zi for sa, zi in zip(s_adapt, z)] + [sa * ri for sa, ri in
                                                             zip(s_adapt, root)]

    def gains(self, s, y):
        """``[a_i, b_i]`` of the standard law ``-a z - b |s|^0.5 sign(s)`` matching eq. 21:
        ``a_i = -(xi_a . theta_a)``, ``b_i = -(xi_b . theta_b) sign(s_i)`` (``sign(0) = +1``)."""
        p = self.p
        return [[-ya, -yb if si >= 0 else yb] for ya, yb, si in zip(y[:p], y[p:], s)]


def make_reaching_law(config) -> ReachingLaw:
    """The reaching law of a :class:`~fmu_controller.config.ControllerConfig`."""
    if config.reaching == "super_twisting":
        return SuperTwisting(config.alpha, config.beta)
    if config.reaching == "sign":
        return SignLaw(config.mu)
    return FuzzySuperTwisting(config.gamma_a, config.gamma_b, config.n_sets, config.mf,
                              config.fuzzy == "it2", config.fou, config.t1_width,
                              config.gain0_values)

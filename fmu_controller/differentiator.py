"""Velocity estimates from positions alone (an option beyond the paper, off by default).

Two estimators of ``q'`` from sampled ``q``, each a pure step function over plain floats (one
joint, one sample) so a C port mirrors them line by line:

* :func:`levant_step`: Levant's first-order robust exact differentiator, the super-twisting
  algorithm applied to ``sigma = z0 - f`` (A. Levant, "Robust exact differentiation via sliding
  mode technique", Automatica 34(3), 1998; the parameters ``lambda_0 = 1.1``,
  ``lambda_1 = 1.5`` recommended in Levant, "Higher-order sliding modes, differentiation and
  output-feedback control", Int. J. Control 76(9-10), 2003)::

      z0' = v0 = -lambda_1 L^(1/2) |z0 - f|^(1/2) sign(z0 - f) + z1
      z1' = -lambda_0 L sign(z0 - f)

  ``L`` bounds ``|f''|`` (here the joint acceleration). Discretised as published in the 2003
  paper (its "discrete-sampling" form): forward Euler with the sampling step ``tau`` and the
  measurement ``f(t_k)`` held over the step, ``z(t_(k+1)) = z(t_k) + tau * rhs(z(t_k), f(t_k))``;
  its accuracy is ``|z1 - f'| <= mu_1 L tau`` without noise and ``O((L eps)^(1/2))`` with a
  measurement noise of size ``eps``. The estimate of ``f'(t_k)`` is ``z1(t_k)``, built from the
  samples up to ``t_(k-1)`` (one sample of lag, accounted for in the sizing rule).
* :func:`lowpass_step`: a first-order low-pass of the measured velocity, backward-Euler
  (``v <- v + dt / (tau + dt) (v_meas - v)``, stable for every ``dt``); its lag is ``tau``.
"""

from __future__ import annotations

import math

__all__ = ["LEVANT_LAMBDA0", "LEVANT_LAMBDA1", "levant_step", "lowpass_step"]

LEVANT_LAMBDA0 = 1.1
LEVANT_LAMBDA1 = 1.5


def levant_step(z0: float, z1: float, f: float, lipschitz: float, tau: float
                ) -> tuple[float, float]:
    """One forward-Euler step of Levant's first-order differentiator (module docstring).

    Parameters
    ----------
    z0, z1 : float
        Estimates of ``f(t_k)`` and ``f'(t_k)``.
    f : float
        The measurement ``f(t_k)``.
    lipschitz : float
        ``L > 0``, a bound of ``|f''|``.
    tau : float
        The step ``t_(k+1) - t_k`` (s), ``>= 0``.

    Returns
    -------
    (z0, z1) at ``t_(k+1)``.
    """
    sigma = z0 - f
    sgn = 1.0 if sigma > 0 else (-1.0 if sigma < 0 else 0.0)
    v0 = -LEVANT_LAMBDA1 * math.sqrt(lipschitz * abs(sigma)) * sgn + z1
    return z0 + tau * v0, z1 - tau * LEVANT_LAMBDA0 * lipschitz * sgn


def lowpass_step(v: float, v_meas: float, tau_f: float, dt: float) -> float:
    """One backward-Euler step of ``tau_f v' = v_meas - v`` over ``dt`` (``tau_f > 0``)."""
    return v + dt / (tau_f + dt) * (v_meas - v)


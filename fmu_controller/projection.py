"""Projection of the G-hat consequents: a poor initial G-hat that learns and stays invertible.

An option beyond the paper (off by default, ``g_floor = 0``). The adaptation law stays eq. 13,
``theta_g(i,j)' = -gamma_g(i,j) s_i u_j xi_g``; after every forward-Euler step of it the rule
consequents are projected so that each rule's square block ``[theta_m(i,j)]_{i,j < p}`` is
strictly row-diagonally dominant with margin ``g_floor`` and keeps the sign of the initial
diagonal ``sigma_i = sign(G-hat(0)_ii)``::

    d_m(i) = sum_{j < p, j != i} |theta_m(i,j)|
    theta_m(i,i) <- sigma_i * max(sigma_i * theta_m(i,i), g_floor + d_m(i))

The basis ``xi_g`` is a convex weight vector (``xi >= 0``, ``sum xi = 1``, for type-1 and for the
interval type-2 basis ``(xi_l + xi_r) / 2`` alike), and the dominance margin is concave in the
matrix, so ``G-hat(x) = sum_m xi_m Theta_m`` is row-diagonally dominant with margin
``>= g_floor`` too. Varah's bound ``||A^-1||_inf <= 1 / margin`` and
``||B||_2 <= sqrt(p) ||B||_inf`` then give ``sigma_min(G-hat(x)) >= g_floor / sqrt(p)`` at every
state, and for ``k > p`` inputs the extra columns only raise ``sigma_min`` (``G G^T`` grows). Only
the diagonal moves: an off-diagonal entry is never changed, so the learning of the coupling is
left as eq. 13 makes it.

The function is pure (no state): the controller calls it after each Euler step of theta.
"""

from __future__ import annotations

import numpy as np

__all__ = ["project_g_hat"]


def project_g_hat(theta_g: np.ndarray, p: int, k: int, diag_sign, g_floor: float) -> np.ndarray:
    """Project the G-hat consequents (see the module docstring); returns a new array.

    Parameters
    ----------
    theta_g : ndarray, shape ``(p k, M)``
        Rows ``(i, j)`` in ``i, j`` order (row ``i k + j`` holds theta_g(i, j)), ``M`` rules.
    p, k : int
        Outputs and inputs (``k >= p``).
    diag_sign : sequence of ``p`` floats
        The sign kept for each diagonal entry (+1 or -1).
    g_floor : float
        Dominance margin, ``> 0``.

    Returns
    -------
    ndarray, shape ``(p k, M)``
    """
    th = np.array(theta_g, dtype=float).reshape(p, k, -1)
    for i in range(p):
        off = np.zeros(th.shape[2])
        for j in range(p):
            if j != i:
                off = off + np.abs(th[i, j])
        sgn = float(diag_sign[i])
        th[i, i] = sgn * np.maximum(sgn * th[i, i], g_floor + off)
    return th.reshape(p * k, -1)

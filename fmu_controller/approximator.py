"""Adaptive fuzzy systems with crisp consequents: the approximators of eqs 6 and 21.

An :class:`AdaptiveFuzzySystem` holds ``B`` parameter vectors ``theta`` (one per approximated
function, rows of a ``(B, M)`` array) over one rule base. Evaluating it at the inputs gives every
output ``y_b = theta_b . xi_b`` and the basis vectors ``xi_b`` the adaptation laws need (eq. 13,
24). The firing is shared by all rows (``F-hat``: the ``p`` outputs ``f_i`` over the same
inputs; ``G-hat``: the ``p k`` entries ``g_ij``) or given per row (the gain systems, one input
``s_i`` each).

Interval type-2 systems type-reduce with :func:`~fmu_controller.type_reduction.type_reduce`
(``xi = (xi_l + xi_r) / 2``, eq. 6); type-1 systems (the FSMC/FSTC baselines) use the normalised
firing ``xi = w / sum w`` directly.
"""

from __future__ import annotations

import numpy as np

from .rulebase import GridRuleBase
from .type_reduction import _reduce

__all__ = ["AdaptiveFuzzySystem"]


class AdaptiveFuzzySystem:
    """``B`` adaptive fuzzy systems over one rule base (eq. 6).

    Parameters
    ----------
    rule_base : GridRuleBase
    n_outputs : int
        ``B``, the number of parameter vectors.
    theta0 : array_like, shape ``(B, M)``, ``(B,)`` or scalar
        Initial consequents; a ``(B,)`` vector sets every rule of row ``b`` to ``theta0[b]`` (so the
        system outputs that constant, since ``sum(xi) = 1``).
    interval : bool
        ``True`` for interval type-2 (type reduction), ``False`` for type-1.
    type_reduction : str
        Method name for interval systems (see :mod:`fmu_controller.type_reduction`).
    """

    def __init__(self, rule_base: GridRuleBase, n_outputs: int, theta0=0.0,
                 interval: bool = True, type_reduction: str = "km") -> None:
        self.rule_base = rule_base
        self.n_outputs = int(n_outputs)
        self.n_rules = rule_base.n_rules
        self.interval = bool(interval)
        self.type_reduction = type_reduction
        t0 = np.asarray(theta0, float)
        if t0.ndim <= 1:
            t0 = np.broadcast_to(t0.reshape(-1, 1) if t0.ndim == 1 else t0,
                                 (self.n_outputs, self.n_rules))
        if t0.shape != (self.n_outputs, self.n_rules):
            raise ValueError(f"theta0: expected shape ({self.n_outputs}, {self.n_rules}), "
                             f"({self.n_outputs},) or a scalar, got {np.shape(theta0)}")
        self.theta0 = np.array(t0, float)
        self.theta = self.theta0.copy()

    def reset(self) -> None:
        """Return ``theta`` to its initial value."""
        self.theta = self.theta0.copy()

    def basis(self, w_lower: np.ndarray, w_upper: np.ndarray,
              theta: np.ndarray | None = None) -> np.ndarray:
        """``xi``, shape ``(B, M)``, for firing ``(M,)`` shared by all rows or ``(B, M)``.

        The interval basis depends on ``theta`` (its order decides the switch points); ``theta``
        defaults to the system's own.
        """
        theta = self.theta if theta is None else theta
        if not self.interval:
            w = np.broadcast_to(w_upper, theta.shape)
            return w / w.sum(axis=-1, keepdims=True)
        shape = theta.shape
        _, _, xi_l, xi_r, _ = _reduce(np.broadcast_to(w_lower, shape),
                                      np.broadcast_to(w_upper, shape), theta,
                                      self.type_reduction)
        return 0.5 * (xi_l + xi_r)

    def evaluate(self, x: np.ndarray, theta: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray, int]:
        """Outputs ``y = theta . xi`` (``(B,)``), basis ``xi`` (``(B, M)``) and the clip count.

        ``x`` has shape ``(n_inputs,)`` (firing shared by all rows) or ``(B, n_inputs)``;
        ``theta`` (default: the system's own) is read, never modified.
        """
        theta = self.theta if theta is None else theta
        w_lower, w_upper, n_clipped = self.rule_base.firing(x)
        xi = self.basis(w_lower, w_upper, theta)
        return np.einsum("bm,bm->b", theta, xi), xi, n_clipped

"""Grid rule bases: the firing intervals of eq. 2 for every rule at once.

The rules cover the full grid of the inputs' sets (rule ``j`` combines one set of each input, the
first input varying slowest), the t-norm is the product, and the firing interval of rule ``j`` is
``[w_lower_j, w_upper_j]`` with ``w_lower_j = prod_i mu_lower(x_i)`` (eq. 2). Firing is computed by
successive outer products over the inputs: a loop over the (few) inputs, none over the rules.
"""

from __future__ import annotations

import numpy as np

from .membership import GaussianPartition, Partition

__all__ = ["GridRuleBase"]


class GridRuleBase:
    """Product-t-norm rule base over the full grid of the inputs' fuzzy sets.

    Parameters
    ----------
    partitions : sequence of Partition
        One partition per input, in input order.

    Attributes
    ----------
    n_inputs, n_rules : int
    lo, hi : ndarray
        The universes of the inputs; inputs are clipped to them before evaluation.
    """

    def __init__(self, partitions: list[Partition] | tuple[Partition, ...]) -> None:
        if len(partitions) == 0:
            raise ValueError("partitions: expected at least one input partition")
        self.partitions = tuple(partitions)
        self.n_inputs = len(self.partitions)
        self.n_sets = tuple(p.n_sets for p in self.partitions)
        self.n_rules = int(np.prod(self.n_sets))
        self.lo = np.array([p.lo for p in self.partitions], float)
        self.hi = np.array([p.hi for p in self.partitions], float)
        gaussian = all(isinstance(p, GaussianPartition) for p in self.partitions)
        self._fused = gaussian and len(set(self.n_sets)) == 1
        if self._fused:
            params = [p.gaussian_parameters() for p in self.partitions]
            self._centers = np.array([c for c, _ in params])  # (d, n)
            self._k = np.stack([k for _, k in params], axis=1)  # (2, d, n)

    def grades(self, x: np.ndarray) -> list[np.ndarray]:
        """Lower/upper grades per input for clipped inputs ``x``: list of ``(..., 2, n_i)``."""
        if self._fused:
            g = np.exp(self._k * (x[..., None, :, None] - self._centers) ** 2)
            return [g[..., i, :] for i in range(self.n_inputs)]
        return [_grades_of(p, x[..., i]) for i, p in enumerate(self.partitions)]

    def firing(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        """Firing intervals at the inputs ``x``.

        Parameters
        ----------
        x : ndarray, shape ``(n_inputs,)`` or ``(B, n_inputs)``
            Crisp inputs; values outside the universe are clipped to it.

        Returns
        -------
        w_lower, w_upper : ndarray, shape ``(n_rules,)`` or ``(B, n_rules)``
        n_clipped : int
            How many input values were outside their universe.
        """
        x = np.asarray(x, float)
        if x.shape[-1] != self.n_inputs or x.ndim > 2:
            raise ValueError(f"x: expected shape ({self.n_inputs},) or (B, {self.n_inputs}), "
                             f"got {x.shape}")
        xc = np.minimum(np.maximum(x, self.lo), self.hi)
        n_clipped = int(np.count_nonzero(xc != x))
        g = self.grades(xc)
        w = g[0]
        for gi in g[1:]:
            w = (w[..., :, None] * gi[..., None, :]).reshape(*w.shape[:-1], -1)
        return w[..., 0, :], w[..., 1, :], n_clipped

    def firing_loop(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Reference implementation: one Python loop over the rules (for tests only)."""
        xc = np.minimum(np.maximum(np.asarray(x, float), self.lo), self.hi)
        per_input = [p.grades(float(xc[i])) for i, p in enumerate(self.partitions)]
        lo, up = np.ones(self.n_rules), np.ones(self.n_rules)
        for j, idx in enumerate(np.ndindex(*self.n_sets)):
            for i, s in enumerate(idx):
                lo[j] *= per_input[i][0, s]
                up[j] *= per_input[i][1, s]
        return lo, up


def _grades_of(p: Partition, x: np.ndarray) -> np.ndarray:
    if np.ndim(x) == 0:
        return p.grades(float(x))
    return np.stack([p.grades(float(v)) for v in np.ravel(x)]).reshape(*np.shape(x), 2, -1)

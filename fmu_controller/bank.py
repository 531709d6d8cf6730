"""A bank of adaptive fuzzy systems evaluated and type-reduced as one padded problem.

A controller owns several adaptive fuzzy systems (eq. 6: F-hat with ``p`` outputs over the state,
G-hat with ``p k`` outputs over the positions; eq. 21: the ``2 p`` gain systems over ``s``). Each
is small, so evaluating them one by one costs mostly numpy call overhead. The bank evaluates them
together: one membership evaluation for every (system, input) pair, the grid firing of each
system by outer products, one gather into a ``(R, M_max)`` firing array (rows of systems with
fewer rules padded with zero firing, which changes neither ``y`` nor ``xi``), and one type
reduction for all ``R`` rows.

Its results equal those of evaluating each system with :class:`~fmu_controller.approximator.
AdaptiveFuzzySystem` (tested). The Karnik-Mendel iteration here starts from the switch points of
the previous call: KM converges to the same fixed point from any start, and the output is
computed from that fixed point alone, so the warm start changes the iteration count, not a bit of
the result.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .membership import GaussianPartition, Partition
from .type_reduction import _TIE_ULPS, _reduce

__all__ = ["BankSystem", "FuzzyBank"]

_EPS = np.finfo(float).eps


@dataclass(frozen=True)
class BankSystem:
    """One adaptive fuzzy system of a bank.

    Attributes
    ----------
    name : str
    slots : tuple of int
        Indices into the bank's input vector, one per antecedent input (grid rule base over them).
    partitions : tuple of Partition
        The fuzzy sets of each input.
    n_rows : int
        How many outputs (parameter vectors) share this system's firing.
    theta0 : tuple of float
        Initial consequent of each row (every rule of row ``r`` starts at ``theta0[r]``).
    """

    name: str
    slots: tuple
    partitions: tuple
    n_rows: int
    theta0: tuple

    @property
    def n_rules(self) -> int:
        return int(np.prod([p.n_sets for p in self.partitions]))


class FuzzyBank:
    """Several adaptive fuzzy systems, one ``(R, M_max)`` parameter array.

    Parameters
    ----------
    systems : sequence of BankSystem
    interval : bool
        Interval type-2 (type reduction) or type-1 (normalised firing).
    type_reduction : str
        Method name (see :mod:`fmu_controller.type_reduction`).
    """

    def __init__(self, systems, interval: bool = True, type_reduction: str = "km") -> None:
        self.systems = tuple(systems)
        self.interval = interval
        self.type_reduction = type_reduction
        self.rows = {}  # name -> slice of bank rows
        entries: list[tuple[int, Partition]] = []
        self._entries_of = []  # per system: entry indices
        r = 0
        for sys_ in self.systems:
            if len(sys_.slots) != len(sys_.partitions) or len(sys_.theta0) != sys_.n_rows:
                raise ValueError(f"{sys_.name}: slots/partitions/theta0 lengths do not match")
            self._entries_of.append(list(range(len(entries), len(entries) + len(sys_.slots))))
            entries.extend(zip(sys_.slots, sys_.partitions))
            self.rows[sys_.name] = slice(r, r + sys_.n_rows)
            r += sys_.n_rows
        self.n_rows = r
        self.n_rules = max(s.n_rules for s in self.systems)
        self._slot = np.array([s for s, _ in entries])
        self._partitions = [p for _, p in entries]
        self._lo = np.array([p.lo for p in self._partitions])
        self._hi = np.array([p.hi for p in self._partitions])
        n_sets = {p.n_sets for p in self._partitions}
        self._fused = (all(isinstance(p, GaussianPartition) for p in self._partitions)
                       and len(n_sets) == 1)
        if self._fused:
            params = [p.gaussian_parameters() for p in self._partitions]
            self._centers = np.array([c for c, _ in params])  # (E, n)
            self._k = np.stack([k for _, k in params], axis=1)  # (2, E, n)
        # Flat firing: the rules of every system side by side (L columns) and one zero column.
        offsets = np.cumsum([0] + [s.n_rules for s in self.systems])
        n_flat = int(offsets[-1]) + 1
        col = np.full((self.n_rows, self.n_rules), n_flat - 1)
        for i, sys_ in enumerate(self.systems):
            col[self.rows[sys_.name], : sys_.n_rules] = offsets[i] + np.arange(sys_.n_rules)
        # Rows of the firing array handed to type reduction: [lower; upper; lower] (3R, M_max),
        # so that [lower; upper] and [upper; lower] are both views (see _basis_km).
        self._gather = np.concatenate([col, col + n_flat, col])
        if self._fused:
            # For Gaussian sets the grid product is exp(sum of the inputs' exponents), and each
            # exponent k (x - c)^2 = k x^2 - 2 k c x + k c^2 is linear in (x^2, x, 1): one matrix
            # maps those features of every (system, input) to the exponents of every rule's
            # lower and upper firing (columns: the flat firing layout, lower then upper).
            n_e = len(entries)
            quad = np.zeros((2 * n_e + 1, 2 * n_flat))
            for i, (sys_, ents) in enumerate(zip(self.systems, self._entries_of)):
                for j, sets in enumerate(np.ndindex(*[p.n_sets for p in sys_.partitions])):
                    for e, set_ in zip(ents, sets):
                        c = self._centers[e, set_]
                        for half in (0, 1):  # 0: lower MF, 1: upper MF
                            k = self._k[half, e, set_]
                            col = half * n_flat + offsets[i] + j
                            quad[e, col] += k
                            quad[n_e + e, col] += -2.0 * k * c
                            quad[2 * n_e, col] += k * c * c
            quad[2 * n_e, n_flat - 1] = quad[2 * n_e, 2 * n_flat - 1] = -1e300  # padding: 0
            self._quad = quad
            self._one = np.ones(1)
        self.theta0 = np.zeros((self.n_rows, self.n_rules))
        for sys_ in self.systems:
            self.theta0[self.rows[sys_.name], : sys_.n_rules] = np.asarray(sys_.theta0)[:, None]
        self._mask = None  # KM warm start (a cache: results do not depend on it)

    def firing(self, v: np.ndarray) -> tuple[np.ndarray, int]:
        """Firing at the input vector ``v``: ``(3R, M_max)`` rows ``[lower; upper; lower]``.

        Also returns how many (system, input) values were clipped at their universe.
        """
        raw = v[self._slot]
        x = np.minimum(np.maximum(raw, self._lo), self._hi)
        n_clipped = int(np.count_nonzero(x != raw))
        if self._fused:
            flat = np.exp(np.concatenate([x * x, x, self._one]) @ self._quad)
        else:
            grades = [p.grades(float(xe)) for p, xe in zip(self._partitions, x)]
            parts = []
            for entries in self._entries_of:
                w = grades[entries[0]]
                for e in entries[1:]:
                    w = (w[:, :, None] * grades[e][:, None, :]).reshape(2, -1)
                parts.append(w)
            parts.append(np.zeros((2, 1)))
            flat = np.concatenate(parts, axis=1).ravel()
        return np.take(flat, self._gather), n_clipped

    def evaluate(self, v: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        """Outputs ``y = theta . xi`` (``(R,)``), bases ``xi`` (``(R, M_max)``), clip count."""
        w3, n_clipped = self.firing(v)
        r = self.n_rows
        if not self.interval:
            up = w3[r: 2 * r]
            xi = up / up.sum(axis=-1, keepdims=True)
        elif self.type_reduction == "km":
            found = self._km(w3, theta)
            if found is not None:
                return found[0], found[1], n_clipped
            _, _, xi_l, xi_r, _ = _reduce(w3[:r], w3[r: 2 * r], theta, "km")
            xi = 0.5 * (xi_l + xi_r)
        else:
            _, _, xi_l, xi_r, _ = _reduce(w3[:r], w3[r: 2 * r], theta, self.type_reduction)
            xi = 0.5 * (xi_l + xi_r)
        return (theta * xi).sum(axis=-1), xi, n_clipped

    def _km(self, w3: np.ndarray, theta: np.ndarray):
        """KM for both ends of every row at once, warm-started; ``(y, xi)`` or None.

        The problem is ``(2, R, M)``: plane 0 holds the left ends (upper firing where
        theta <= y), plane 1 the right ends (lower firing where theta <= y); theta broadcasts
        over the planes. The switch test carries the tie tolerance of
        :mod:`fmu_controller.type_reduction`, so the converged weights are the final basis.
        Returns None when a zero denominator turns up (zero lower firings), for the general
        path to handle.
        """
        r, m = self.n_rows, self.n_rules
        below = w3[r:].reshape(2, r, m)  # [w_upper; w_lower]
        above = w3[: 2 * r].reshape(2, r, m)  # [w_lower; w_upper]
        tol = (_TIE_ULPS * _EPS) * np.abs(theta).max(axis=-1)
        mask = self._mask
        if mask is None:
            mid = w3[:r] + w3[r: 2 * r]
            y0 = (theta * mid).sum(axis=-1) / mid.sum(axis=-1)
            mask = np.broadcast_to(theta <= (y0 + tol)[:, None], (2, r, m))
        key = mask.tobytes()
        for _ in range(m + 1):
            ww = np.where(mask, below, above)
            den = ww.sum(axis=-1)
            y = (theta * ww).sum(axis=-1) / den
            mask = theta <= (y + tol)[..., None]
            new_key = mask.tobytes()  # comparing bytes is much cheaper than (a == b).all()
            if new_key == key:
                break
            key = new_key
        if not den.all():
            self._mask = None
            return None
        self._mask = mask
        xi2 = ww / den[..., None]
        return 0.5 * (y[0] + y[1]), 0.5 * (xi2[0] + xi2[1])

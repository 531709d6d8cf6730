"""A bank of adaptive fuzzy systems evaluated and type-reduced as one problem.

A controller owns several adaptive fuzzy systems (eq. 6: F-hat with ``p`` outputs over the state,
G-hat with ``p k`` outputs over the positions; eq. 21: the ``2 p`` gain systems over ``s``). Each
is small, so evaluating them one by one costs mostly numpy call overhead. The bank evaluates them
together: one membership evaluation for every (system, input) pair, the grid firing of every
rule of every system at once, one gather into a flat firing vector with one entry per (row,
rule) (``L`` entries: the rows of one system side by side, each with its system's rules), and
one type reduction for all ``R`` rows, whose per-row sums are products with a ``(L, R)`` 0/1
matrix.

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
        Initial consequents: one per row (every rule of row ``r`` starts at ``theta0[r]``) or
        one per row and rule (row-major, ``n_rows * n_rules`` values).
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
    """Several adaptive fuzzy systems, one flat parameter vector of ``L`` entries.

    Entry ``i`` is rule ``rule_of[i]`` of bank row ``row_of[i]``; the rows of a system are
    consecutive, so ``theta[system_slice(name)].reshape(n_rows, n_rules)`` is that system's
    ``theta``.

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
        self._entries_of = []  # per system: its (system, input) entries
        r = 0
        for sys_ in self.systems:
            if len(sys_.slots) != len(sys_.partitions) or len(sys_.theta0) not in (
                    sys_.n_rows, sys_.n_rows * sys_.n_rules):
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

        # The firing of every system's rules side by side: lower (n_fire values), then upper.
        offsets = np.cumsum([0] + [s.n_rules for s in self.systems])
        n_fire = int(offsets[-1])
        # Parameter entries: per system, its rows one after the other, each with all its rules.
        row_of, rule_of, fire_of = [], [], []
        self._slices = {}
        for i, sys_ in enumerate(self.systems):
            start = len(row_of)
            for row in range(self.rows[sys_.name].start, self.rows[sys_.name].stop):
                row_of += [row] * sys_.n_rules
                rule_of += list(range(sys_.n_rules))
                fire_of += list(offsets[i] + np.arange(sys_.n_rules))
            self._slices[sys_.name] = slice(start, len(row_of))
        self.size = len(row_of)
        self.row_of = np.array(row_of)
        self.rule_of = np.array(rule_of)
        fire_of = np.array(fire_of)
        # Rows of the firing handed to type reduction: [lower; upper; lower] (3, L), so that
        # [lower; upper] and [upper; lower] are both views (see _km).
        self._gather = np.stack([fire_of, fire_of + n_fire, fire_of])
        # first entry of every row: per-row sums are np.add.reduceat(a, row_starts)
        self.row_starts = np.array([self._slices[s.name].start + k * s.n_rules
                                    for s in self.systems for k in range(s.n_rows)])
        if self._fused:
            # For Gaussian sets the grid product is exp(sum of the inputs' exponents), and each
            # exponent k (x - c)^2 = k x^2 - 2 k c x + k c^2 is linear in (x^2, x, 1): one matrix
            # maps those features of every (system, input) to the exponents of every rule's
            # lower and upper firing.
            n_e = len(entries)
            quad = np.zeros((2 * n_e + 1, 2 * n_fire))
            for i, (sys_, ents) in enumerate(zip(self.systems, self._entries_of)):
                for j, sets in enumerate(np.ndindex(*[p.n_sets for p in sys_.partitions])):
                    for e, set_ in zip(ents, sets):
                        c = self._centers[e, set_]
                        for half in (0, 1):  # 0: lower MF, 1: upper MF
                            k = self._k[half, e, set_]
                            col = half * n_fire + offsets[i] + j
                            quad[e, col] += k
                            quad[n_e + e, col] += -2.0 * k * c
                            quad[2 * n_e, col] += k * c * c
            self._quad = quad
            self._one = np.ones(1)
        self.theta0 = np.concatenate([
            np.asarray(s.theta0, float) if len(s.theta0) == s.n_rows * s.n_rules
            else np.repeat(np.asarray(s.theta0, float), s.n_rules) for s in self.systems])
        self._mask = None  # KM warm start (a cache: results do not depend on it)

    def system_slice(self, name: str) -> slice:
        """The parameter entries of system ``name`` (its rows, each with all its rules)."""
        return self._slices[name]

    def row_sums(self, a: np.ndarray) -> np.ndarray:
        """Per-row sums of a ``(..., L)`` array: ``(..., R)``."""
        return np.add.reduceat(a, self.row_starts, axis=-1)

    def spread(self, per_row: np.ndarray) -> np.ndarray:
        """Per-row values ``(..., R)`` repeated to every entry of the row: ``(..., L)``."""
        return per_row.take(self.row_of, axis=-1)

    def padded(self, flat: np.ndarray) -> np.ndarray:
        """A flat ``(..., L)`` array as ``(..., R, M_max)`` (missing rules zero)."""
        out = np.zeros(flat.shape[:-1] + (self.n_rows, self.n_rules))
        out[..., self.row_of, self.rule_of] = flat
        return out

    def firing(self, v: np.ndarray) -> tuple[np.ndarray, int]:
        """Firing at the input vector ``v``: ``(3, L)`` rows ``[lower; upper; lower]``.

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
            flat = np.concatenate(parts, axis=1).ravel()
        return flat.take(self._gather), n_clipped

    def evaluate(self, v: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        """Outputs ``y = theta . xi`` per row (``(R,)``), bases ``xi`` (``(L,)``), clip count."""
        w3, n_clipped = self.firing(v)
        if not self.interval:
            up = w3[1]
            xi = up / self.spread(self.row_sums(up))
        elif self.type_reduction == "km":
            found = self._km(w3, theta)
            if found is not None:
                return found[0], found[1], n_clipped
            xi = self._reduce_padded(w3, theta, "km")
        else:
            xi = self._reduce_padded(w3, theta, self.type_reduction)
        return self.row_sums(theta * xi), xi, n_clipped

    def _reduce_padded(self, w3: np.ndarray, theta: np.ndarray, method: str) -> np.ndarray:
        """Any method of :mod:`fmu_controller.type_reduction` on the padded ``(R, M)`` layout
        (missing rules at zero firing change neither y nor xi)."""
        lo, up, th = self.padded(w3[0]), self.padded(w3[1]), self.padded(theta)
        _, _, xi_l, xi_r, _ = _reduce(lo, up, th, method)
        return 0.5 * (xi_l + xi_r)[self.row_of, self.rule_of]

    def _km(self, w3: np.ndarray, theta: np.ndarray):
        """KM for both ends of every row at once, warm-started; ``(y, xi)`` or None.

        Plane 0 holds the left ends (upper firing where theta <= y), plane 1 the right ends
        (lower firing where theta <= y). The switch test carries the tie tolerance of
        :mod:`fmu_controller.type_reduction`, so the converged weights are the final basis.
        Returns None when a zero denominator turns up (zero lower firings), for the general
        path to handle.
        """
        below, above = w3[1:], w3[:2]  # [w_upper; w_lower], [w_lower; w_upper]
        starts, row_of = self.row_starts, self.row_of
        add_at = np.add.reduceat
        tol = (_TIE_ULPS * _EPS) * np.maximum.reduceat(np.abs(theta), starts)
        mask = self._mask
        if mask is None:
            mid = w3[0] + w3[1]
            y0 = add_at(theta * mid, starts) / add_at(mid, starts)
            mask = np.broadcast_to(theta <= (y0 + tol).take(row_of), (2, self.size))
        key = mask.tobytes()
        for _ in range(self.n_rules + 1):
            ww = np.where(mask, below, above)
            den = add_at(ww, starts, axis=1)
            y = add_at(theta * ww, starts, axis=1) / den
            mask = theta <= (y + tol).take(row_of, axis=1)
            new_key = mask.tobytes()  # comparing bytes is much cheaper than (a == b).all()
            if new_key == key:
                break
            key = new_key
        if not den.all():
            self._mask = None
            return None
        self._mask = mask
        xi2 = ww / den.take(row_of, axis=1)
        return 0.5 * (y[0] + y[1]), 0.5 * (xi2[0] + xi2[1])

"""Membership functions: the fuzzy partition of one input's universe.

A partition holds every fuzzy set of one input and evaluates all of them at once, returning the
lower and upper membership grades as an array of shape ``(2, n_sets)`` (row 0 lower, row 1 upper).
A type-1 partition returns equal rows, so every type-2 algorithm reduces to its type-1 result.

The paper's figures 2-6 (the MFs) are missing; DESIGN.md section 2 fixes the default: three
Gaussian sets per input with centres ``{-r, 0, r}``; IT2 sets have an uncertain standard deviation
in ``[0.3 r, 0.5 r]``, type-1 sets use ``0.4 r``. Inputs are clipped to their universe ``[lo, hi]``
before evaluation (flat shoulders).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "MEAN_SPREAD_FRAC",
    "TRIANGLE_FOU",
    "Partition",
    "GaussianPartition",
    "GaussianMeanPartition",
    "TrapezoidPartition",
    "gaussian_partition",
    "triangular_partition",
    "make_partition",
]


#: Half-width of the uncertain mean of an IT2 ``gauss_mean`` set, as a fraction of the spacing.
MEAN_SPREAD_FRAC = 0.1
#: Footprint of uncertainty of IT2 triangles (upper widened, lower narrowed), fraction of the
#: spacing.
TRIANGLE_FOU = 0.2


def _check_universe(lo: float, hi: float) -> None:
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise ValueError(f"universe: expected finite lo < hi, got [{lo}, {hi}]")


@dataclass(frozen=True)
class Partition:
    """Base class: the sets of one input over the universe ``[lo, hi]``."""

    lo: float
    hi: float

    @property
    def n_sets(self) -> int:  # pragma: no cover - overridden
        raise NotImplementedError

    def clip(self, x: float) -> tuple[float, bool]:
        """Clip ``x`` to the universe; return the clipped value and whether it was clipped."""
        if x < self.lo:
            return self.lo, True
        if x > self.hi:
            return self.hi, True
        return x, False

    def grades(self, x: float) -> np.ndarray:
        """Lower and upper grades of every set at ``x`` (already clipped), shape ``(2, n_sets)``."""
        raise NotImplementedError  # pragma: no cover


@dataclass(frozen=True)
class GaussianPartition(Partition):
    """Gaussian sets with an uncertain standard deviation (eq. 2's ``mu^L``, ``mu^R``).

    ``mu_lower(x) = exp(-(x - c)^2 / (2 sigma_lower^2))`` and likewise for the upper MF with
    ``sigma_upper >= sigma_lower``. Equal sigmas give a type-1 Gaussian partition.
    """

    centers: tuple[float, ...] = ()
    sigma_lower: tuple[float, ...] = ()
    sigma_upper: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        _check_universe(self.lo, self.hi)
        c = np.asarray(self.centers, float)
        sl = np.asarray(self.sigma_lower, float)
        su = np.asarray(self.sigma_upper, float)
        if c.ndim != 1 or c.size == 0 or sl.shape != c.shape or su.shape != c.shape:
            raise ValueError("centers, sigma_lower, sigma_upper: expected equal non-empty 1-D")
        if not (np.all(sl > 0) and np.all(su >= sl) and np.all(np.isfinite(su))):
            raise ValueError(
                "sigma_lower, sigma_upper: expected 0 < sigma_lower <= sigma_upper < inf, got "
                f"{self.sigma_lower}, {self.sigma_upper}"
            )

    @property
    def n_sets(self) -> int:
        return len(self.centers)

    def gaussian_parameters(self) -> tuple[np.ndarray, np.ndarray]:
        """Centres ``(n_sets,)`` and ``-1/(2 sigma^2)`` for lower and upper, ``(2, n_sets)``."""
        sig = np.array([self.sigma_lower, self.sigma_upper], float)
        return np.asarray(self.centers, float), -0.5 / sig**2

    def grades(self, x: float) -> np.ndarray:
        c, k = self.gaussian_parameters()
        return np.exp(k * (x - c) ** 2)


@dataclass(frozen=True)
class GaussianMeanPartition(Partition):
    """Gaussian sets with an uncertain mean in ``[c - spread, c + spread]`` and fixed sigma.

    Upper MF: 1 between the two means, the nearer Gaussian outside. Lower MF: the smaller of the
    two Gaussians. ``spread = 0`` gives a type-1 Gaussian partition.
    """

    centers: tuple[float, ...] = ()
    spread: tuple[float, ...] = ()
    sigma: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        _check_universe(self.lo, self.hi)
        c = np.asarray(self.centers, float)
        if c.ndim != 1 or c.size == 0 or len(self.spread) != c.size or len(self.sigma) != c.size:
            raise ValueError("centers, spread, sigma: expected equal non-empty 1-D")
        if not (np.all(np.asarray(self.sigma) > 0) and np.all(np.asarray(self.spread) >= 0)):
            raise ValueError("sigma > 0 and spread >= 0 expected")

    @property
    def n_sets(self) -> int:
        return len(self.centers)

    def grades(self, x: float) -> np.ndarray:
        c = np.asarray(self.centers, float)
        d = np.asarray(self.spread, float)
        k = -0.5 / np.asarray(self.sigma, float) ** 2
        g1 = np.exp(k * (x - (c - d)) ** 2)
        g2 = np.exp(k * (x - (c + d)) ** 2)
        inside = np.abs(x - c) <= d
        upper = np.where(inside, 1.0, np.maximum(g1, g2))
        return np.array([np.minimum(g1, g2), upper])


@dataclass(frozen=True)
class TrapezoidPartition(Partition):
    """Trapezoidal (or triangular: b == c) sets with a lower and an upper MF.

    ``lower`` and ``upper`` are sequences of ``(a, b, c, d, height)``, one per set, with
    ``a <= b <= c <= d`` and ``0 < height <= 1``. The lower MF must lie under the upper MF
    (checked on a grid of the universe).
    """

    lower: tuple[tuple[float, float, float, float, float], ...] = ()
    upper: tuple[tuple[float, float, float, float, float], ...] = ()

    def __post_init__(self) -> None:
        _check_universe(self.lo, self.hi)
        lo = np.asarray(self.lower, float)
        up = np.asarray(self.upper, float)
        if lo.ndim != 2 or lo.shape[1] != 5 or lo.shape != up.shape or lo.shape[0] == 0:
            raise ValueError("lower, upper: expected equal non-empty lists of (a, b, c, d, height)")
        for name, p in (("lower", lo), ("upper", up)):
            if not (np.all(np.diff(p[:, :4], axis=1) >= 0) and np.all(p[:, 4] > 0)
                    and np.all(p[:, 4] <= 1)):
                raise ValueError(f"{name}: expected a <= b <= c <= d and 0 < height <= 1")
        grid = np.linspace(self.lo, self.hi, 201)
        if np.any(_trapezoid(grid[:, None], lo) > _trapezoid(grid[:, None], up) + 1e-12):
            raise ValueError("lower: the lower MF must lie under the upper MF")

    @property
    def n_sets(self) -> int:
        return len(self.lower)

    def grades(self, x: float) -> np.ndarray:
        return np.array([_trapezoid(x, np.asarray(self.lower, float)),
                         _trapezoid(x, np.asarray(self.upper, float))])


def _trapezoid(x, p: np.ndarray) -> np.ndarray:
    a, b, c, d, h = p.T
    with np.errstate(divide="ignore", invalid="ignore"):
        rise = np.where(b > a, (x - a) / (b - a), (x >= a).astype(float))
        fall = np.where(d > c, (d - x) / (d - c), (x <= d).astype(float))
    return h * np.clip(np.minimum(rise, fall), 0.0, 1.0)


def gaussian_partition(
    radius: float, n_sets: int = 3, fou: tuple[float, float] | None = (0.3, 0.5),
    t1_width: float = 0.4,
) -> GaussianPartition:
    """The default partition of DESIGN.md: ``n_sets`` Gaussians evenly over ``[-radius, radius]``.

    ``fou=(0.3, 0.5)`` gives IT2 sets with sigma in ``[0.3 r, 0.5 r]``; ``fou=None`` gives type-1
    sets with sigma ``t1_width * r``. For ``n_sets != 3`` the widths scale with the centre spacing
    (``r`` is replaced by the spacing ``2 r / (n_sets - 1)``).
    """
    if not radius > 0:
        raise ValueError(f"radius: expected > 0, got {radius}")
    if n_sets < 1:
        raise ValueError(f"n_sets: expected >= 1, got {n_sets}")
    centers = tuple(np.linspace(-radius, radius, n_sets)) if n_sets > 1 else (0.0,)
    spacing = 2 * radius / (n_sets - 1) if n_sets > 1 else radius
    if fou is None:
        sig_lo = sig_up = (t1_width * spacing,) * n_sets
    else:
        if not 0 < fou[0] <= fou[1]:
            raise ValueError(f"fou: expected 0 < lower <= upper, got {fou}")
        sig_lo, sig_up = (fou[0] * spacing,) * n_sets, (fou[1] * spacing,) * n_sets
    return GaussianPartition(-radius, radius, tuple(float(c) for c in centers), sig_lo, sig_up)


def triangular_partition(radius: float, n_sets: int = 3, fou: float | None = TRIANGLE_FOU
                         ) -> TrapezoidPartition:
    """Triangular sets centred evenly over ``[-radius, radius]``, neighbours crossing at 0.5.

    ``fou`` widens the upper triangles and narrows the lower ones by that fraction of the
    spacing; ``None`` gives type-1 triangles.
    """
    if not radius > 0 or n_sets < 2:
        raise ValueError("radius > 0 and n_sets >= 2 expected")
    centers = np.linspace(-radius, radius, n_sets)
    h = centers[1] - centers[0]
    f = 0.0 if fou is None else float(fou)
    if not 0 <= f < 1:
        raise ValueError(f"fou: expected 0 <= fou < 1, got {fou}")
    big = 10 * radius  # shoulders of the outer sets reach past the universe

    def tri(width: float) -> tuple:
        rows = []
        for i, c in enumerate(centers):
            left = c - width if i > 0 else -big
            right = c + width if i < n_sets - 1 else big
            rows.append((left, c, c, right, 1.0))
        return tuple(rows)

    return TrapezoidPartition(-radius, radius, tri(h * (1 - f)), tri(h * (1 + f)))


def make_partition(family: str, radius: float, n_sets: int = 3, it2: bool = True,
                   fou: tuple[float, float] = (0.3, 0.5), t1_width: float = 0.4) -> Partition:
    """Factory by family name: ``"gauss_std"``, ``"gauss_mean"`` or ``"triangular"``."""
    if family == "gauss_std":
        return gaussian_partition(radius, n_sets, fou if it2 else None, t1_width)
    if family == "gauss_mean":
        spacing = 2 * radius / (n_sets - 1) if n_sets > 1 else radius
        centers = tuple(float(c) for c in np.linspace(-radius, radius, n_sets))
        spread = (MEAN_SPREAD_FRAC * spacing if it2 else 0.0,) * n_sets
        return GaussianMeanPartition(-radius, radius, centers, spread,
                                     (t1_width * spacing,) * n_sets)
    if family == "triangular":
        return triangular_partition(radius, n_sets, TRIANGLE_FOU if it2 else None)
    raise ValueError(f"family: expected 'gauss_std', 'gauss_mean' or 'triangular', got {family!r}")

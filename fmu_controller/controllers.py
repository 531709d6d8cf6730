"""The adaptive fuzzy sliding-mode controllers: IT2-AFSTC (eq. 23), FSTC (eq. 35), FSMC (eq. 34).

One :class:`Controller` class serves all three: the adaptive fuzzy approximator of ``F`` and ``G``
(eqs 6, 13) is shared, and the reaching law (:mod:`fmu_controller.reaching`) is what differs.

Sampled-data operation (DESIGN.md, "Discretisation and timing"): ``step(t_k, x(t_k), x_d(t_k))``
returns ``u_k``. The adaptation laws and the integrator ``z`` are forward-Euler: the rates found at
``t_(k-1)`` are applied over the period actually elapsed, ``t_k - t_(k-1)``, at the start of step
``k``, so a host that changes its communication step is handled correctly.
"""

from __future__ import annotations

import math

import numpy as np

from .bank import BankSystem, FuzzyBank
from .config import ControllerConfig, config_from_dict, paper_config
from .membership import make_partition
from .reaching import make_reaching_law

__all__ = [
    "Controller",
    "ControllerConfig",
    "config_from_dict",
    "make_controller",
    "paper_config",
    "sliding_surface_weights",
    "pinv_apply",
]

PINV_RCOND = 1e-6  # singular values below PINV_RCOND * sigma_max are dropped (DESIGN.md)


def sliding_surface_weights(lam, n: int) -> np.ndarray:
    """Weights ``a_m`` of ``s = sum_m a_m e^(m)`` (eq. 7), shape ``(n, p)``.

    ``s = (d/dt + lambda)^(n-1) e = sum_{j=0}^{n-1} C(n-1, j) lambda^j e^(n-1-j)``, so the
    derivative of order ``m`` has weight ``C(n-1, n-1-m) lambda^(n-1-m)``. The ``delta`` of eq. 8
    (exponent ``n-j-1``, DESIGN.md) is ``sum_{m=1}^{n-1} a_(m-1) e^(m)``.
    """
    lam = np.asarray(lam, float)
    return np.array([math.comb(n - 1, n - 1 - m) * lam ** (n - 1 - m) for m in range(n)])


def pinv_apply(g: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, float]:
    """``G^+ v`` with the Moore-Penrose pseudo-inverse, and the smallest singular value of G.

    Singular values below ``PINV_RCOND * sigma_max`` are dropped. A 2 x 2 G uses the closed form
    (inverse by cofactors when well conditioned); any other shape, or a near-singular 2 x 2, the
    SVD.
    """
    if g.shape == (2, 2):
        a, b, c, d = g.ravel().tolist()
        fro2 = a * a + b * b + c * c + d * d
        det = a * d - b * c
        smax = math.sqrt(0.5 * (fro2 + math.sqrt(max(fro2 * fro2 - 4.0 * det * det, 0.0))))
        smin = abs(det) / smax if smax > 0 else 0.0
        if smin >= PINV_RCOND * smax and smax > 0:
            v1, v2 = v.tolist()
            return np.array([(d * v1 - b * v2) / det, (a * v2 - c * v1) / det]), smin
    sv = np.linalg.svd(g, compute_uv=False)
    return np.linalg.pinv(g, rcond=PINV_RCOND) @ v, float(sv[-1]) if sv.size else 0.0


class Controller:
    """A sampled-data adaptive fuzzy sliding-mode controller for the systems of eq. 5.

    Parameters
    ----------
    config : ControllerConfig

    Attributes (after a step)
    -------------------------
    u : ndarray (k,)        the control of the last step
    s, e : ndarray (p,)      sliding surface (eq. 7) and tracking error ``x_d - x``
    f_hat : ndarray (p,)     F-hat (eq. 6);  g_hat : ndarray (p, k)  G-hat
    sigma_min : float        smallest singular value of G-hat
    gains : ndarray (p, 2)   super-twisting gains ``[a_i, b_i]`` (FSMC: ``[mu_i, 0]``)
    clipped_count : int      inputs clipped at their universe in the last step
    """

    def __init__(self, config: ControllerConfig) -> None:
        if not isinstance(config, ControllerConfig):
            raise TypeError("config: expected a ControllerConfig")
        self.config = c = config
        self.n, self.p, self.k = n, p, k = c.n, c.p, c.k
        it2 = c.fuzzy == "it2"

        def partition(radius):
            return make_partition(c.mf, radius, c.n_sets, it2=it2, fou=c.fou,
                                  t1_width=c.t1_width)

        # Bank inputs: the state, then s_i / s_radius_i (the gain systems' universes are [-1, 1]).
        f_idx, g_idx = c.f_input_indices, c.g_input_indices
        self.reaching = make_reaching_law(c)
        systems = [
            BankSystem("F", f_idx, tuple(partition(c.state_radius[i]) for i in f_idx), p,
                       (0.0,) * p),
            BankSystem("G", g_idx, tuple(partition(c.state_radius[i]) for i in g_idx), p * k,
                       tuple(float(g) for g in np.ravel(c.g_hat0))),
            *self.reaching.systems(n * p),
        ]
        self.bank = FuzzyBank(systems, interval=it2, type_reduction=c.type_reduction)
        self._gamma = np.concatenate([np.asarray(c.gamma_f, float),
                                      np.ravel(np.asarray(c.gamma_g, float)),
                                      self.reaching.gamma])
        self._inv_s_radius = 1.0 / np.asarray(c.s_radius, float)
        self._weights = sliding_surface_weights(c.lam, n)
        self.reset()

    # --- inspection ----------------------------------------------------------------------------

    def _rows(self, first: str, count: int) -> np.ndarray:
        start = self.bank.rows[first].start
        return self.theta[start: start + count]

    @property
    def theta_f(self) -> np.ndarray:
        """theta_f(i) of eq. 6, shape ``(p, M_F)``."""
        return self._rows("F", self.p)[:, : self.bank.systems[0].n_rules]

    @property
    def theta_g(self) -> np.ndarray:
        """theta_g(i, j) of eq. 6 (rows in ``i, j`` order), shape ``(p k, M_G)``."""
        return self._rows("G", self.p * self.k)[:, : self.bank.systems[1].n_rules]

    @property
    def theta_gains(self) -> np.ndarray:
        """theta_a(i), theta_b(i) of eq. 21 (rows ``a_1..a_p, b_1..b_p``; empty if fixed)."""
        rows = [self.theta[self.bank.rows[s.name]][:, : s.n_rules] for s in self.bank.systems[2:]]
        return np.concatenate(rows) if rows else np.zeros((0, 0))


    # --- state ---------------------------------------------------------------------------------

    def reset(self) -> None:
        """Back to the freshly constructed state (initial thetas, zero integrators, no clock)."""
        p, k = self.p, self.k
        self.theta = self.bank.theta0.copy()
        self.z = np.zeros(p)
        self.t = None  # time of the last step
        self.steps = 0
        self._rate = np.zeros_like(self.theta)
        self._sign_s = np.zeros(p)
        self.u = np.zeros(k)
        self.s = np.zeros(p)
        self.e = np.zeros(p)
        self.f_hat = np.zeros(p)
        self.g_hat = np.asarray(self.config.g_hat0, float).copy()
        self.sigma_min = float(np.linalg.svd(self.g_hat, compute_uv=False)[-1])
        self._y_reach = np.zeros(len(self.reaching.gamma))
        self.clipped_count = 0

    _ARRAYS = ("theta", "z", "_rate", "_sign_s", "u", "s", "e", "f_hat", "g_hat", "_y_reach")

    def get_state(self) -> dict:
        """Every theta, integrator, pending rate and counter, as JSON-safe plain data."""
        st = {name: getattr(self, name).tolist() for name in self._ARRAYS}
        st.update(t=self.t, steps=self.steps, sigma_min=self.sigma_min,
                  clipped_count=self.clipped_count, config=self.config.name)
        return st

    def set_state(self, state: dict) -> None:
        """Restore a state from :meth:`get_state` (copied: later steps never alias it)."""
        try:
            arrays = {name: np.array(state[name], float) for name in self._ARRAYS}
            t, steps = state["t"], int(state["steps"])
            sigma_min, clipped = float(state["sigma_min"]), int(state["clipped_count"])
        except KeyError as exc:
            raise ValueError(f"state: missing entry {exc.args[0]!r}") from None
        for name, a in arrays.items():
            if a.shape != np.shape(getattr(self, name)):
                raise ValueError(f"state: {name} has shape {a.shape}, expected "
                                 f"{np.shape(getattr(self, name))} for this configuration")
        for name, a in arrays.items():
            setattr(self, name, a)
        self.t = None if t is None else float(t)
        self.steps, self.sigma_min, self.clipped_count = steps, sigma_min, clipped

    # --- the control step ----------------------------------------------------------------------

    def step(self, t: float, x, ref) -> np.ndarray:
        """One sampled-data control step at ``t`` (eqs 7, 8, 11/23, 13, 24).

        Parameters
        ----------
        t : float
            Sample time ``t_k``; must not decrease.
        x : array_like, shape ``(n p,)``
            Measured state ``[x, x', ..., x^(n-1)]``.
        ref : array_like, shape ``((n + 1) p,)``
            Reference and its derivatives ``[x_d, x_d', ..., x_d^(n)]``.

        Returns
        -------
        u : ndarray, shape ``(k,)``

        Raises
        ------
        ValueError
            For a wrong shape, a non-finite value (unless ``on_invalid="hold"``) or a decreasing
            ``t``; the controller's state is left exactly as it was.
        """
        n, p, k = self.n, self.p, self.k
        x = np.asarray(x, float)
        ref = np.asarray(ref, float)
        if x.shape != (n * p,):
            raise ValueError(f"x: expected shape ({n * p},), got {x.shape}")
        if ref.shape != ((n + 1) * p,):
            raise ValueError(f"ref: expected shape ({(n + 1) * p},), got {ref.shape}")
        # one reduction tells finite inputs apart (an overflow to inf is sorted out below)
        if not math.isfinite(t + float(x @ x) + float(ref @ ref)):
            bad = self._first_non_finite(t, x, ref)
            if bad is not None:
                if self.config.on_invalid == "hold":
                    return self.u.copy()
                raise ValueError(f"{bad}: expected a finite value")
        dt = 0.0 if self.t is None else t - self.t
        if dt < 0:
            raise ValueError(f"t: expected t >= {self.t} (the last step), got {t}")

        # Forward Euler over the elapsed period, into new arrays (committed only on success).
        cfg = self.config
        theta = self.theta + dt * self._rate
        if cfg.theta_bound is not None:
            theta = np.clip(theta, -cfg.theta_bound, cfg.theta_bound)
        z = self.z + dt * self._sign_s

        err = (ref[: n * p] - x).reshape(n, p)  # e^(m) = x_d^(m) - x^(m), m = 0..n-1
        ws = self._weights * err
        s = ws.sum(axis=0)
        delta = (self._weights[:-1] * err[1:]).sum(axis=0) if n > 1 else 0.0
        s_adapt = s if cfg.dead_zone == 0 else np.where(np.abs(s) < cfg.dead_zone, 0.0, s)

        y, xi, clipped = self.bank.evaluate(np.concatenate([x, s * self._inv_s_radius]), theta)
        f_hat = y[:p]
        g_hat = y[p: p + p * k].reshape(p, k)
        y_reach = y[p + p * k:]
        u_st, factor_r = self.reaching.evaluate(s, z, y_reach, s_adapt)
        u, sigma_min = pinv_apply(g_hat, ref[n * p:] - f_hat + delta - u_st)
        if cfg.u_max is not None:
            u = np.clip(u, -cfg.u_max, cfg.u_max)
        if not math.isfinite(float(u @ u)):
            raise ValueError(f"u: the control is not finite ({u.tolist()}); G-hat sigma_min = "
                             f"{sigma_min}")

        # Rates of eq. 13 (f: -gamma_f s_i xi; g: -gamma_g s_i u_j xi) and of the reaching law
        # (eq. 24), applied over the next period.
        factor = np.concatenate([s_adapt, np.outer(s_adapt, u).ravel(), factor_r])
        rate = (self._gamma * factor)[:, None] * xi
        rate = -rate if cfg.leakage == 0 else -rate - cfg.leakage * (theta - self.bank.theta0)

        self.theta, self.z, self._rate = theta, z, rate
        self._sign_s = np.sign(s)
        self.t = float(t)
        self.steps += 1
        self.u, self.s, self.e = u, s, err[0]
        self.f_hat, self.g_hat, self.sigma_min = f_hat, g_hat, sigma_min
        self._y_reach = y_reach
        self.clipped_count = clipped
        return u.copy()

    @property
    def gains(self) -> np.ndarray:
        """Super-twisting gains ``[a_i, b_i]`` at the last step (FSMC: ``[mu_i, 0]``)."""
        return self.reaching.gains(self.s, self._y_reach)

    @staticmethod
    def _first_non_finite(t, x, ref) -> str | None:
        if not math.isfinite(t):
            return "t"
        if not np.all(np.isfinite(x)):
            return f"x[{int(np.flatnonzero(~np.isfinite(x))[0])}]"
        if not np.all(np.isfinite(ref)):
            return f"ref[{int(np.flatnonzero(~np.isfinite(ref))[0])}]"
        return None


def make_controller(config: ControllerConfig | str | dict = "IT2-AFSTC") -> Controller:
    """A controller from a config, a paper run name (see :func:`paper_config`) or a dict."""
    if isinstance(config, str):
        config = paper_config(config)
    elif isinstance(config, dict):
        config = config_from_dict(config)
    return Controller(config)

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
from .differentiator import levant_step, lowpass_step
from .membership import make_partition
from .projection import project_g_hat
from .reaching import make_reaching_law, z_integrand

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


def pinv_apply(g, v) -> tuple[list, float]:
    """``G^+ v`` with the Moore-Penrose pseudo-inverse, and the smallest singular value of G.

    ``g`` is a ``(p, k)`` array (or nested lists), ``v`` a sequence of ``p`` floats; the result
    is a list of ``k`` floats. Singular values below ``PINV_RCOND * sigma_max`` are dropped. A
    2 x 2 G uses the closed form (inverse by cofactors when well conditioned); any other shape,
    or a near-singular 2 x 2, the SVD.
    """
    g = np.asarray(g, float)
    if g.shape == (2, 2):
        u, smin = _pinv_2x2(*g.ravel().tolist(), *v)
        if u is not None:
            return u, smin
    sv = np.linalg.svd(g, compute_uv=False)
    u = np.linalg.pinv(g, rcond=PINV_RCOND) @ np.asarray(v, float)
    return u.tolist(), float(sv[-1]) if sv.size else 0.0


def _pinv_2x2(a: float, b: float, c: float, d: float, v1: float, v2: float):
    """Closed-form ``G^-1 v`` of ``G = [[a, b], [c, d]]`` and its sigma_min; ``(None, smin)``
    when G is too close to singular for the inverse (then the SVD path applies)."""
    fro2 = a * a + b * b + c * c + d * d
    det = a * d - b * c
    smax = math.sqrt(0.5 * (fro2 + math.sqrt(max(fro2 * fro2 - 4.0 * det * det, 0.0))))
    smin = abs(det) / smax if smax > 0 else 0.0
    if smax > 0 and smin >= PINV_RCOND * smax:
        return [(d * v1 - b * v2) / det, (a * v2 - c * v1) / det], smin
    return None, smin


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
        # -gamma per bank row: the adaptation laws are theta' = -gamma * factor * xi
        self._neg_gamma = -np.concatenate([np.asarray(c.gamma_f, float),
                                           np.ravel(np.asarray(c.gamma_g, float)),
                                           self.reaching.gamma])
        self._inv_s_radius = [1.0 / r for r in c.s_radius]
        # universe centres: the bank sees x - c and (s - c_s) / r_s (None: zero-centred, the
        # paper's universes, evaluated without the subtraction)
        xc = [float(v) for v in c.state_centre] if c.state_centre is not None else []
        sc = [float(v) for v in c.s_centre] if c.s_centre is not None else []
        self._centres = None
        if any(xc) or any(sc):
            self._centres = (xc or [0.0] * (n * p), sc or [0.0] * p)
        w = sliding_surface_weights(c.lam, n)
        # s_i = sum_m w[m][i] e^(m)_i, delta_i = sum_{m>=1} w[m-1][i] e^(m)_i (eqs 7, 8), as
        # (weight, index into the flattened error) pairs per output
        self._s_terms = [[(float(w[m, i]), m * p + i) for m in range(n)] for i in range(p)]
        self._delta_terms = [[(float(w[m - 1, i]), m * p + i) for m in range(1, n)]
                             for i in range(p)]
        # options beyond the paper (all off by default)
        self._phi = list(c.phi_values) if c.reaching != "sign" else [0.0] * p
        self._phi_on = any(v > 0 for v in self._phi)
        self._g_slice = self.bank.system_slice("G")
        self._g_diag_sign = [1.0 if c.g_hat0[i][i] > 0 else -1.0 for i in range(p)]
        self.reset()

    # --- inspection ----------------------------------------------------------------------------

    def system_theta(self, name: str) -> np.ndarray:
        """The parameters of one fuzzy system of the bank (``"F"``, ``"G"``, ``"a[1]"``, ...),
        shape ``(rows, rules)`` (a copy)."""
        sys_ = next(s for s in self.bank.systems if s.name == name)
        return self.theta[self.bank.system_slice(name)].reshape(sys_.n_rows, sys_.n_rules)

    @property
    def theta_f(self) -> np.ndarray:
        """theta_f(i) of eq. 6, shape ``(p, M_F)``."""
        return self.system_theta("F")

    @property
    def theta_g(self) -> np.ndarray:
        """theta_g(i, j) of eq. 6 (rows in ``i, j`` order), shape ``(p k, M_G)``."""
        return self.system_theta("G")

    @property
    def theta_gains(self) -> np.ndarray:
        """theta_a(i), theta_b(i) of eq. 21 (rows ``a_1..a_p, b_1..b_p``; empty if fixed)."""
        rows = [self.system_theta(s.name) for s in self.bank.systems[2:]]
        return np.concatenate(rows) if rows else np.zeros((0, 0))

    # --- state ---------------------------------------------------------------------------------

    def reset(self) -> None:
        """Back to the freshly constructed state (initial thetas, zero integrators, no clock)."""
        n, p, k = self.n, self.p, self.k
        self.theta = self.bank.theta0.copy()
        self._rate = np.zeros_like(self.theta)
        self.t = None  # time of the last step
        self.steps = 0
        self._z = [0.0] * p
        self._sign_s = [0.0] * p
        # velocity estimator (velocity != "measured"): z0, z1 (Levant) or the filtered x'
        # (low-pass, in _vel1), and the last measured x
        self._vel0 = [0.0] * p
        self._vel1 = [0.0] * p
        self._x_prev = [0.0] * p
        self._err_f = [0.0] * (n * p)  # the filtered errors (err_tau > 0)
        self._u = [0.0] * k
        self._s = [0.0] * p
        self._e = [0.0] * p
        # bank outputs (F-hat, G-hat, gain systems): each row's initial constant
        self._y = self.bank.theta0[self.bank.row_starts].tolist()
        self.sigma_min = float(np.linalg.svd(np.asarray(self.config.g_hat0, float),
                                             compute_uv=False)[-1])
        self.clipped_count = 0

    _LISTS = ("_z", "_sign_s", "_vel0", "_vel1", "_x_prev", "_err_f", "_u", "_s", "_e", "_y")

    def first_non_finite(self) -> tuple[str, float] | None:
        """``(quantity, value)`` of the first learned quantity or output that is not finite
        (theta, the pending rates, the integrals z, the velocity estimator, u, s, e, the bank
        outputs y, sigma_min), or None: an OK step leaves every one finite (the native
        controller checks the same quantities before it commits, ``step_unhealthy``)."""
        for name, arr in (("theta", self.theta), ("rate", self._rate)):
            if not np.isfinite(arr).all():
                return name, float(arr.flat[int(np.argmin(np.isfinite(arr)))])
        for name in ("_z", "_vel0", "_vel1", "_x_prev", "_err_f", "_u", "_s", "_e", "_y"):
            for x in getattr(self, name):
                if not math.isfinite(x):
                    return name.lstrip("_"), float(x)
        if not math.isfinite(self.sigma_min):
            return "sigma_min", float(self.sigma_min)
        return None

    def get_state(self) -> dict:
        """Every theta, integrator, pending rate and counter, as JSON-safe plain data."""
        st = {name: list(getattr(self, name)) for name in self._LISTS}
        st.update(theta=self.theta.tolist(), rate=self._rate.tolist(), t=self.t,
                  steps=self.steps, sigma_min=self.sigma_min, clipped_count=self.clipped_count,
                  config=self.config.name)
        return st

    def set_state(self, state: dict) -> None:
        """Restore a state from :meth:`get_state` (copied: later steps never alias it)."""
        try:
            lists = {name: [float(v) for v in state[name]] for name in self._LISTS}
            theta = np.array(state["theta"], float)
            rate = np.array(state["rate"], float)
            t, steps = state["t"], int(state["steps"])
            sigma_min, clipped = float(state["sigma_min"]), int(state["clipped_count"])
        except KeyError as exc:
            raise ValueError(f"state: missing entry {exc.args[0]!r}") from None
        if theta.shape != self.theta.shape or rate.shape != self.theta.shape:
            raise ValueError(f"state: theta has shape {theta.shape}, expected "
                             f"{self.theta.shape} for this configuration")
        for name, v in lists.items():
            if len(v) != len(getattr(self, name)):
                raise ValueError(f"state: {name} has {len(v)} values, expected "
                                 f"{len(getattr(self, name))} for this configuration")
        for name, v in lists.items():
            setattr(self, name, v)
        self.theta, self._rate = theta, rate
        self.t = None if t is None else float(t)
        self.steps, self.sigma_min, self.clipped_count = steps, sigma_min, clipped

    # --- what a user inspects (arrays, copies) --------------------------------------------

    @property
    def u(self) -> np.ndarray:
        """The control of the last step, ``(k,)``."""
        return np.array(self._u)

    @property
    def s(self) -> np.ndarray:
        """Sliding surface (eq. 7) at the last step, ``(p,)``."""
        return np.array(self._s)

    @property
    def e(self) -> np.ndarray:
        """Tracking error ``x_d - x`` at the last step, ``(p,)``."""
        return np.array(self._e)

    @property
    def z(self) -> np.ndarray:
        """``z_i = integral sign(s_i) dt`` (DESIGN.md), ``(p,)``."""
        return np.array(self._z)

    @property
    def f_hat(self) -> np.ndarray:
        """F-hat (eq. 6) at the last step, ``(p,)``."""
        return np.array(self._y[: self.p])

    @property
    def g_hat(self) -> np.ndarray:
        """G-hat (eq. 6) at the last step, ``(p, k)``."""
        p, k = self.p, self.k
        return np.array(self._y[p: p + p * k]).reshape(p, k)

    @property
    def gains(self) -> np.ndarray:
        """Super-twisting gains ``[a_i, b_i]`` at the last step (FSMC: ``[mu_i, 0]``)."""
        return np.array(self.gain_values())

    def output_values(self) -> tuple[list, list, list, float]:
        """``(s, e, gains, sigma_min)`` of the last step as plain lists and a float (no numpy;
        for loops and FMU adapters)."""
        return self._s, self._e, self.gain_values(), self.sigma_min

    def gain_values(self) -> list:
        """:attr:`gains` as a list of ``[a_i, b_i]`` pairs (no numpy; for FMU adapters)."""
        return self.reaching.gains(self._s, self._y[self.p + self.p * self.k:])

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
        n, p = self.n, self.p
        x = np.asarray(x, float)
        ref = np.asarray(ref, float)
        if x.shape != (n * p,):
            raise ValueError(f"x: expected shape ({n * p},), got {x.shape}")
        if ref.shape != ((n + 1) * p,):
            raise ValueError(f"ref: expected shape ({(n + 1) * p},), got {ref.shape}")
        return np.array(self.step_values(t, x.tolist(), ref.tolist()))

    def step_values(self, t: float, x: list, ref: list) -> list:
        """:meth:`step` on plain lists of floats (checked for length); returns ``u`` as a list."""
        n, p, k = self.n, self.p, self.k
        if len(x) != n * p or len(ref) != (n + 1) * p:
            raise ValueError(f"x, ref: expected {n * p} and {(n + 1) * p} values, got "
                             f"{len(x)} and {len(ref)}")
        # one sum tells finite inputs apart (an overflow to inf is sorted out below)
        if not math.isfinite(t + sum(x) + sum(ref)):
            bad = self._first_non_finite(t, x, ref)
            if bad is not None:
                if self.config.on_invalid == "hold":
                    return list(self._u)
                raise ValueError(f"{bad}: expected a finite value")
        dt = 0.0 if self.t is None else t - self.t
        if dt < 0:
            raise ValueError(f"t: expected t >= {self.t} (the last step), got {t}")
        cfg = self.config
        if cfg.velocity != "measured":
            vel0, vel1, x = self._estimate_velocity(dt, x)

        # Forward Euler over the elapsed period, into new objects (committed only on success).
        theta = self.theta + dt * self._rate
        if cfg.theta_bound is not None:
            theta = np.clip(theta, -cfg.theta_bound, cfg.theta_bound)
        if cfg.g_floor > 0:
            theta[self._g_slice] = project_g_hat(
                theta[self._g_slice].reshape(p * k, -1), p, k, self._g_diag_sign,
                cfg.g_floor).ravel()
        z = [zi + dt * si for zi, si in zip(self._z, self._sign_s)]

        err = [r - xi for r, xi in zip(ref, x)]  # e^(m)_i = x_d^(m)_i - x^(m)_i, m < n
        if cfg.err_tau > 0 and self.t is not None:  # the error low-pass starts at e(t_0)
            err = [lowpass_step(f, ei, cfg.err_tau, dt) for f, ei in zip(self._err_f, err)]
        s = [sum([w * err[j] for w, j in terms]) for terms in self._s_terms]
        delta = [sum([w * err[j] for w, j in terms]) for terms in self._delta_terms]
        dz = cfg.dead_zone
        s_adapt = s if dz == 0 else [0.0 if abs(si) < dz else si for si in s]

        if self._centres is None:
            v = np.array(x + [si * ri for si, ri in zip(s, self._inv_s_radius)])
        else:
            xc, sc = self._centres
            v = np.array([xi - ci for xi, ci in zip(x, xc)]
                         + [(si - ci) * ri for si, ci, ri in zip(s, sc, self._inv_s_radius)])
        y_arr, xi, clipped = self.bank.evaluate(v, theta)
        y = y_arr.tolist()
        pk = p * k
        u_st, factor_r = self.reaching.evaluate(s, z, y[p + pk:], s_adapt)
        rhs = [r - f + d - us for r, f, d, us in zip(ref[n * p:], y[:p], delta, u_st)]
        u = None
        if p == k == 2:
            u, sigma_min = _pinv_2x2(*y[2:6], *rhs)
        if u is None:
            u, sigma_min = pinv_apply(y_arr[p: p + pk].reshape(p, k), rhs)
        if cfg.u_max is not None:
            u = [min(max(uj, -cfg.u_max), cfg.u_max) for uj in u]
        if not all(map(math.isfinite, u)):
            raise ValueError(f"u: the control is not finite ({u}); G-hat sigma_min = "
                             f"{sigma_min}")

        # Rates of eq. 13 (f: -gamma_f s_i xi; g: -gamma_g s_i u_j xi) and of the reaching law
        # (eq. 24), applied over the next period.
        factor = s_adapt + [si * uj for si in s_adapt for uj in u] + factor_r
        rate = self.bank.spread(self._neg_gamma * np.array(factor)) * xi
        if cfg.leakage > 0:
            rate -= cfg.leakage * (theta - self.bank.theta0)

        self.theta, self._rate, self._z = theta, rate, z
        if cfg.err_tau > 0:
            self._err_f = err
        if self._phi_on:
            self._sign_s = z_integrand(s, self._phi)
        else:
            self._sign_s = [1.0 if si > 0 else (-1.0 if si < 0 else 0.0) for si in s]
        if cfg.velocity != "measured":
            self._vel0, self._vel1, self._x_prev = vel0, vel1, x[:p]
        self.t = float(t)
        self.steps += 1
        self._u, self._s, self._e, self._y = u, s, err[:p], y
        self.sigma_min, self.clipped_count = sigma_min, clipped
        return list(u)

    def _estimate_velocity(self, dt: float, x: list) -> tuple[list, list, list]:
        """The estimator's new state and ``x`` with its velocity part replaced (n = 2).

        First step: Levant starts at ``z0 = x``, ``z1 = 0``; the low-pass at the measured ``x'``.
        Later steps advance the estimator over the elapsed ``dt`` (the Euler step of
        :func:`~fmu_controller.differentiator.levant_step` uses the previous sample, as
        published; the low-pass uses the current measured ``x'``).
        """
        p, cfg = self.p, self.config
        q, v_meas = x[:p], x[p:2 * p]
        if cfg.velocity == "levant":
            if self.t is None:
                vel0, vel1 = list(q), [0.0] * p
            else:
                pairs = [levant_step(a, b, f, cfg.diff_lipschitz, dt)
                         for a, b, f in zip(self._vel0, self._vel1, self._x_prev)]
                vel0, vel1 = [a for a, _ in pairs], [b for _, b in pairs]
        else:  # lowpass
            vel0 = [0.0] * p
            vel1 = (list(v_meas) if self.t is None else
                    [lowpass_step(v, vm, cfg.vel_tau, dt) for v, vm in zip(self._vel1, v_meas)])
        return vel0, vel1, list(q) + vel1

    @staticmethod
    def _first_non_finite(t, x, ref) -> str | None:
        if not math.isfinite(t):
            return "t"
        for name, values in (("x", x), ("ref", ref)):
            for i, v in enumerate(values):
                if not math.isfinite(v):
                    return f"{name}[{i}]"
        return None


def make_controller(config: ControllerConfig | str | dict = "IT2-AFSTC") -> Controller:
    """A controller from a config, a paper run name (see :func:`paper_config`) or a dict."""
    if isinstance(config, str):
        config = paper_config(config)
    elif isinstance(config, dict):
        config = config_from_dict(config)
    return Controller(config)

"""Sinusoidal reference trajectory generator (paper section 5.2: ``q_d = [sin t, cos t]``)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .arm import finite_float

__all__ = ["SignalReference", "SinusoidReference", "smooth_step_polynomials"]


def _channel_values(name: str, value: Any, p: int | None) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a sequence of finite reals, got {value!r}") from exc
    if p is not None and len(vals) != p:
        raise ValueError(f"{name} must have {p} entries (one per channel), got {len(vals)}")
    if len(vals) == 0:
        raise ValueError(f"{name} must have at least one entry")
    if not all(math.isfinite(v) for v in vals):
        raise ValueError(f"{name} must be finite, got {list(vals)}")
    return vals


class SinusoidReference:
    """Per-channel sinusoid ``q_d,i(t) = offset_i + amplitude_i sin(omega_i t + phase_i)``.

    Parameters
    ----------
    amplitude, omega, phase, offset : sequence of float, length p
        Per-channel amplitude (rad), angular frequency (rad/s), phase (rad) and offset (rad).
        Defaults give the paper's reference ``q_d = [sin t, cos t]`` (p = 2).

    Notes
    -----
    :meth:`evaluate` returns ``[q_d, q_d', q_d'']`` stacked, shape ``(3 p,)``, which is the
    ``ref`` input of the controllers for the order-2 arm.
    """

    def __init__(
        self,
        amplitude: Sequence[float] = (1.0, 1.0),
        omega: Sequence[float] = (1.0, 1.0),
        phase: Sequence[float] = (0.0, math.pi / 2.0),
        offset: Sequence[float] = (0.0, 0.0),
    ) -> None:
        self.amplitude = _channel_values("amplitude", amplitude, None)
        p = len(self.amplitude)
        self.omega = _channel_values("omega", omega, p)
        self.phase = _channel_values("phase", phase, p)
        self.offset = _channel_values("offset", offset, p)
        self.p = p

    def evaluate(self, t: float) -> np.ndarray:
        """Reference and its first two derivatives at ``t``: ``[q_d, q_d', q_d'']``, (3 p,).

        Raises
        ------
        ValueError
            ``t`` not a finite real.
        """
        return np.array(self.values(t))

    def values(self, t: float) -> list[float]:
        """:meth:`evaluate` as a list of floats (no numpy; for loops and FMU adapters)."""
        tt = finite_float("t", t)
        p = self.p
        out = [0.0] * (3 * p)
        for i in range(p):
            a = self.amplitude[i]
            w = self.omega[i]
            arg = w * tt + self.phase[i]
            s = math.sin(arg)
            c = math.cos(arg)
            out[i] = self.offset[i] + a * s
            out[p + i] = a * w * c
            out[2 * p + i] = -a * w * w * s
        return out

    def to_dict(self) -> dict[str, list[float]]:
        """JSON-safe parameters."""
        return {
            "amplitude": list(self.amplitude),
            "omega": list(self.omega),
            "phase": list(self.phase),
            "offset": list(self.offset),
        }

    def __repr__(self) -> str:
        d = self.to_dict()
        return "SinusoidReference(" + ", ".join(f"{k}={v}" for k, v in d.items()) + ")"


def smooth_step_polynomials(n: int) -> list[list[float]]:
    """Coefficients (ascending powers of T) of P_m, m = 0..n, with
    ``d^m/dz^m tanh(z) = P_m(tanh z)``: P_0 = T, P_(m+1) = P_m'(T) (1 - T^2)."""
    polys = [[0.0, 1.0]]
    for _ in range(n):
        c = polys[-1]
        d = [i * c[i] for i in range(1, len(c))]  # P'
        nxt = [0.0] * (len(d) + 2)
        for i, v in enumerate(d):
            nxt[i] += v
            nxt[i + 2] -= v
        polys.append(nxt)
    return polys


class SignalReference:
    """A reference of p channels with derivatives up to order n, for any system of the class.

    Channel i: ``x_d,i(t) = offset_i + sum_m amplitude_im sin(omega_im t + phase_im)
    + sum_q height_iq (1 + tanh((t - time_iq) / rise_iq)) / 2`` (sinusoids with an offset,
    sums of them, smoothed steps). :meth:`values` returns ``[x_d, x_d', ..., x_d^(n)]``
    stacked in blocks of p (the ``ref`` input of a controller of order n), derivatives in
    closed form (the tanh step's through :func:`smooth_step_polynomials`).

    Parameters
    ----------
    p, n : int
        Channels (>= 1) and highest derivative (>= 0).
    offset : sequence of float (p,)
    amplitude, omega, phase : p x S nested sequences (S sinusoids per channel, may be 0)
    step_height, step_time, step_rise : p x Q nested sequences (Q steps; rise > 0)
    """

    def __init__(self, p: int, n: int, offset=None, amplitude=None, omega=None, phase=None,
                 step_height=None, step_time=None, step_rise=None) -> None:
        if not (isinstance(p, int) and p >= 1 and isinstance(n, int) and n >= 0):
            raise ValueError(f"p, n: expected integers p >= 1, n >= 0, got {p!r}, {n!r}")
        self.p, self.n = p, n
        self.offset = _channel_values("offset", offset if offset is not None else [0.0] * p, p)

        def table(name, value, default_cols, fill):
            if value is None:
                value = [[fill] * default_cols for _ in range(p)]
            try:
                rows = [tuple(float(x) for x in row) for row in value]
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{name}: expected {p} lists of finite reals, got {value!r}"
                                 ) from exc
            if len(rows) != p:
                raise ValueError(f"{name}: expected {p} rows (one per channel), got {len(rows)}")
            if not all(math.isfinite(x) for r in rows for x in r):
                raise ValueError(f"{name}: values must be finite, got {value!r}")
            return tuple(rows)

        self.amplitude = table("amplitude", amplitude, 1, 1.0)
        ns = len(self.amplitude[0])
        self.omega = table("omega", omega, ns, 1.0)
        self.phase = table("phase", phase, ns, 0.0)
        self.step_height = table("step_height", step_height, 0, 0.0)
        nq = len(self.step_height[0])
        self.step_time = table("step_time", step_time, nq, 0.0)
        self.step_rise = table("step_rise", step_rise, nq, 1.0)
        for name, tab, cols in (("amplitude", self.amplitude, ns), ("omega", self.omega, ns),
                                ("phase", self.phase, ns),
                                ("step_height", self.step_height, nq),
                                ("step_time", self.step_time, nq),
                                ("step_rise", self.step_rise, nq)):
            if any(len(r) != cols for r in tab):
                raise ValueError(f"{name}: expected {cols} values per channel")
        if any(r <= 0 for row in self.step_rise for r in row):
            raise ValueError(f"step_rise: expected values > 0, got {self.step_rise!r}")
        self.sines, self.steps = ns, nq
        self._polys = smooth_step_polynomials(n)

    def values(self, t: float) -> list[float]:
        """``[x_d, x_d', ..., x_d^(n)]`` at ``t``, blocks of p, as a list of floats."""
        tt = finite_float("t", t)
        p, n = self.p, self.n
        out = [0.0] * ((n + 1) * p)
        for i in range(p):
            out[i] = self.offset[i]
            for a, w, ph in zip(self.amplitude[i], self.omega[i], self.phase[i]):
                arg = w * tt + ph
                sn, cs = math.sin(arg), math.cos(arg)
                cyc = (sn, cs, -sn, -cs)
                wm = 1.0
                for m in range(n + 1):
                    out[m * p + i] += a * wm * cyc[m % 4]
                    wm *= w
            for hgt, ts, tau in zip(self.step_height[i], self.step_time[i], self.step_rise[i]):
                tn = math.tanh((tt - ts) / tau)
                scale = hgt / 2.0
                for m in range(n + 1):
                    c = self._polys[m]
                    val = 0.0
                    for coef in reversed(c):  # Horner
                        val = val * tn + coef
                    out[m * p + i] += scale * ((1.0 + val) if m == 0 else val)
                    scale /= tau
        return out

    def evaluate(self, t: float) -> np.ndarray:
        """:meth:`values` as an array, shape ``((n + 1) p,)``."""
        return np.array(self.values(t))

"""Sinusoidal reference trajectory generator (paper section 5.2: ``q_d = [sin t, cos t]``)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .arm import finite_float

__all__ = ["SinusoidReference"]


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

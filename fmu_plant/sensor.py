"""Sensor realism: the measurements a real arm gives (pure numpy, no FMI).

A :class:`Sensor` turns the true state ``x(t_k) = [q1, q2, q1', q2']`` of the arm into the
measurement the controller reads, once per control period, in this order per channel ``c``
(``c = 0..3`` for ``q[1], q[2], dq[1], dq[2]``):

1. **noise**: ``y = x_c + std_c * n_c(k)``, with ``n_c(k)`` standard normal from a generator
   of channel ``c`` alone, seeded ``numpy.random.SeedSequence([seed, c])``: a channel's noise
   does not change when another channel's settings change, and the same seed gives the same
   samples bit for bit;
2. **quantisation**: ``y = step_c * round(y / step_c)`` (mid-tread, round half to even;
   ``step_c = 0`` is off), the resolution of an encoder or an ADC;
3. **delay** of ``delay`` whole samples: the controller reads at ``t_k`` the measurement made at
   ``t_(k - delay)``; before the first ``delay`` samples exist, it reads the first measurement
   (the sensor is assumed at rest before ``t_0``).

All settings are plain data (:class:`SensorParams`); :meth:`Sensor.measure` is called once per
period, in time order, and :meth:`Sensor.reset` starts over bit-identically.
"""

from __future__ import annotations

import copy
import math
from collections import deque
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

__all__ = ["SENSOR_CHANNELS", "SensorParams", "Sensor"]

#: Channel names, in the order of the arm's state.
SENSOR_CHANNELS = ("q[1]", "q[2]", "dq[1]", "dq[2]")
_MAX_DELAY = 10_000


def _four(name: str, value: Any) -> tuple[float, float, float, float]:
    try:
        seq = tuple(float(v) for v in value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected 4 numbers >= 0 (one per channel "
                         f"{SENSOR_CHANNELS}), got {value!r}") from exc
    if len(seq) != 4 or not all(math.isfinite(v) and v >= 0 for v in seq):
        raise ValueError(f"{name}: expected 4 finite numbers >= 0 (one per channel "
                         f"{SENSOR_CHANNELS}), got {value!r}")
    return seq  # type: ignore[return-value]


@dataclass(frozen=True)
class SensorParams:
    """Settings of a :class:`Sensor` (all off by default: the measurement is the true state).

    Parameters
    ----------
    noise_std : 4 floats >= 0
        Standard deviation of the Gaussian noise per channel ``q[1], q[2], dq[1], dq[2]``
        (rad, rad/s).
    quantum : 4 floats >= 0
        Quantisation step per channel (0 = off).
    delay : int
        Delay in whole samples, ``0 <= delay <= 10000``.
    seed : int
        Seed of the noise, ``0 <= seed < 2**63``.
    """

    noise_std: tuple = (0.0, 0.0, 0.0, 0.0)
    quantum: tuple = (0.0, 0.0, 0.0, 0.0)
    delay: int = 0
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "noise_std", _four("noise_std", self.noise_std))
        object.__setattr__(self, "quantum", _four("quantum", self.quantum))
        for name, hi in (("delay", _MAX_DELAY), ("seed", 2**63 - 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or not 0 <= v <= hi:
                raise ValueError(f"{name}: expected an integer in [0, {hi}], got {v!r}")
            object.__setattr__(self, name, int(v))

    @classmethod
    def velocity_noise(cls, std: float, seed: int = 0, **kw: Any) -> SensorParams:
        """Noise of ``std`` on both velocity channels only (the issue-13 noise level)."""
        return cls(noise_std=(0.0, 0.0, std, std), seed=seed, **kw)

    @property
    def active(self) -> bool:
        """True if the sensor changes the measurement at all."""
        return bool(any(self.noise_std) or any(self.quantum) or self.delay)

    def to_dict(self) -> dict:
        """Plain data (lists for tuples)."""
        d = asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


class Sensor:
    """Noise, quantisation and delay of the arm's measurement (see the module docstring).

    Parameters
    ----------
    params : SensorParams, optional
    """

    def __init__(self, params: SensorParams | None = None) -> None:
        self.params = SensorParams() if params is None else params
        if not isinstance(self.params, SensorParams):
            raise TypeError("params: expected a SensorParams")
        self.reset()

    def reset(self) -> None:
        """Back to the start: fresh noise generators (same seed), empty delay line."""
        seed = self.params.seed
        self._rngs = [np.random.default_rng(np.random.SeedSequence([seed, c]))
                      for c in range(len(SENSOR_CHANNELS))]
        self._line: deque = deque()
        self.samples = 0

    def get_state(self) -> dict:
        """The generators' states, the delay line and the sample count (JSON-safe, copied)."""
        return {"rngs": [r.bit_generator.state for r in self._rngs],
                "line": [list(y) for y in self._line], "samples": self.samples,
                "params": self.params.to_dict()}

    def set_state(self, state: dict) -> None:
        """Restore a state of :meth:`get_state` (of a sensor with the same parameters)."""
        try:
            rngs, line, samples = state["rngs"], state["line"], int(state["samples"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"state: not a sensor state ({exc})") from None
        if state.get("params") != self.params.to_dict() or len(rngs) != len(self._rngs):
            raise ValueError("state: saved by a sensor with other parameters")
        fresh = [np.random.default_rng() for _ in rngs]
        for r, s in zip(fresh, rngs):
            r.bit_generator.state = copy.deepcopy(s)
        self._rngs = fresh
        self._line = deque([float(v) for v in y] for y in line)
        self.samples = samples

    def measure(self, x: Sequence[float]) -> list[float]:
        """The measurement read at this period from the true state ``x`` (4 floats).

        Raises ValueError if ``x`` does not have 4 values, if a quantisation overflows (a
        value over a quantum that is not finite), or if a channel's measurement is not finite
        (a finite ``x`` plus noise, or rounded to a quantum, beyond the largest double).
        """
        if len(x) != 4:
            raise ValueError(f"x: expected 4 values {SENSOR_CHANNELS}, got {len(x)}")
        p = self.params
        y = []
        for c, xc in enumerate(x):
            v = float(xc)
            std = p.noise_std[c]
            if std > 0:
                v += std * float(self._rngs[c].standard_normal())
            q = p.quantum[c]
            if q > 0:
                r = v / q
                if not math.isfinite(r):
                    raise ValueError(f"quantisation of {SENSOR_CHANNELS[c]} overflows: {v!r} / "
                                     f"quantum {q!r} is not finite")
                v = q * round(r)
            if not math.isfinite(v):
                raise ValueError(f"measurement of {SENSOR_CHANNELS[c]} overflows: "
                                 f"{float(xc)!r} with noise_std {std!r} and quantum {q!r} "
                                 f"gives {v!r}")
            y.append(v)
        self.samples += 1
        if p.delay == 0:
            return y
        line = self._line
        if not line:
            line.extend([y] * p.delay)
        line.append(y)
        return list(line.popleft())

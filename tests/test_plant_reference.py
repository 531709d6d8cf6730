"""Tests of the sinusoidal reference generator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmu_plant.reference import SinusoidReference


def test_paper_default_is_sin_cos():
    ref = SinusoidReference()
    for t in (0.0, 0.3, 2.0, 19.7):
        r = ref.evaluate(t)
        assert r.shape == (6,)
        np.testing.assert_allclose(
            r,
            [math.sin(t), math.cos(t), math.cos(t), -math.sin(t), -math.sin(t), -math.cos(t)],
            atol=1e-15,
        )


@pytest.mark.parametrize("t", [0.0, 0.71, 5.3])
def test_derivatives_match_finite_differences(t):
    ref = SinusoidReference(amplitude=(0.7, 1.3, 0.2), omega=(2.0, 0.5, 3.0),
                            phase=(0.1, -1.0, 2.0), offset=(0.3, -0.2, 0.0))
    p = 3
    eps = 1e-5
    r0, rp, rm = ref.evaluate(t), ref.evaluate(t + eps), ref.evaluate(t - eps)
    # central differences: position -> velocity, velocity -> acceleration
    np.testing.assert_allclose((rp[:p] - rm[:p]) / (2 * eps), r0[p:2 * p], atol=1e-8)
    np.testing.assert_allclose((rp[p:2 * p] - rm[p:2 * p]) / (2 * eps), r0[2 * p:], atol=1e-8)
    np.testing.assert_allclose((rp[:p] - 2 * r0[:p] + rm[:p]) / eps**2, r0[2 * p:], atol=1e-4)


def test_bad_inputs():
    with pytest.raises(ValueError, match="omega"):
        SinusoidReference(omega=(1.0,))
    with pytest.raises(ValueError, match="phase"):
        SinusoidReference(phase=(0.0, float("nan")))
    with pytest.raises(ValueError, match="amplitude"):
        SinusoidReference(amplitude=3.0)
    with pytest.raises(ValueError, match=r"^t must be a finite real number, got nan"):
        SinusoidReference().evaluate(float("nan"))

"""Metrics of DESIGN.md section 3 on analytic signals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.study.metrics import METRIC_KEYS, compute_metrics

H = 1e-3
T = np.arange(20001) * H  # t_k = k h over [0, 20]


def test_keys_and_shapes():
    e = np.column_stack([np.sin(T), np.cos(T)])
    m = compute_metrics(T, e, e, H)
    assert tuple(m) == METRIC_KEYS
    assert all(isinstance(v, list) and len(v) == 2 for v in m.values())


def test_sine_rms_max_iae():
    # 1 Hz sine: 20 full periods over [0, 20), 15 over [5, 20)
    e = 0.3 * np.sin(2 * math.pi * T)
    m = compute_metrics(T, e, np.zeros_like(T), H)
    assert m["rms_e"][0] == pytest.approx(0.3 / math.sqrt(2), rel=1e-4)
    assert m["rms_e_ss"][0] == pytest.approx(0.3 / math.sqrt(2), rel=1e-4)
    assert m["max_e_ss"][0] == pytest.approx(0.3, rel=1e-6)
    # integral of |0.3 sin(2 pi t)| over 20 s = 20 * 0.3 * 2 / pi
    assert m["iae"][0] == pytest.approx(20 * 0.6 / math.pi, rel=1e-4)


def test_window_rule_includes_ss_start():
    e = np.where(T < 5.0 - 1e-12, 0.0, 1.0)  # zero before 5 s, one from the sample t = 5.0
    e[5000] = 2.0  # the sample at t_5000 = 5000 * 1e-3 belongs to the window (t_k >= ss_start)
    m = compute_metrics(T, e, np.zeros_like(T), H)
    assert m["max_e_ss"][0] == 2.0
    n_ss = 15001
    assert m["rms_e_ss"][0] == pytest.approx(math.sqrt((n_ss - 1 + 4.0) / n_ss), rel=1e-12)


def test_total_variation():
    # triangle wave between 0 and 1, 1 Hz: TV = 2 per second
    u = 2 * np.abs(T - np.floor(T + 0.5))
    m = compute_metrics(T, np.zeros_like(T), u, H)
    assert m["tv_u"][0] == pytest.approx(40.0, rel=1e-9)
    assert m["tv_u_per_s_ss"][0] == pytest.approx(2.0, rel=1e-9)
    assert m["peak_u"][0] == pytest.approx(1.0)
    # a step of 3 at t = 2 s: TV 3 over the run, none in the window
    step = np.where(T < 2.0, 0.0, -3.0)
    m = compute_metrics(T, np.zeros_like(T), step, H)
    assert m["tv_u"][0] == pytest.approx(3.0)
    assert m["tv_u_per_s_ss"][0] == 0.0
    assert m["peak_u"][0] == 3.0


def test_constant_u_has_no_chattering():
    m = compute_metrics(T, np.zeros_like(T), np.full((T.size, 2), 4.2), H)
    assert max(m["chattering_ss"]) < 1e-9
    # a slow 0.2 Hz sine is almost entirely removed by the 10 Hz high-pass
    slow = np.sin(2 * math.pi * 0.2 * T)
    m = compute_metrics(T, np.zeros_like(T), slow, H)
    assert m["chattering_ss"][0] < 1e-4


def test_50hz_sine_keeps_its_rms():
    u = np.column_stack([0.8 * np.sin(2 * math.pi * 50 * T), 2.0 + np.sin(2 * math.pi * 50 * T)])
    m = compute_metrics(T, np.zeros((T.size, 2)), u, H)
    assert m["chattering_ss"][0] == pytest.approx(0.8 / math.sqrt(2), rel=2e-3)
    assert m["chattering_ss"][1] == pytest.approx(1.0 / math.sqrt(2), rel=2e-3)


def test_bad_inputs():
    with pytest.raises(ValueError, match=r"^h must be > 0 \(range \(0, inf\)\), got 0.0"):
        compute_metrics(T, T, T, 0.0)
    with pytest.raises(ValueError, match=r"^e must have \d+ rows \(one per time sample\), got \d+"):
        compute_metrics(T, T[:-1], T, H)
    with pytest.raises(ValueError, match="ss_start"):
        compute_metrics(T, T, T, H, ss_start=30.0)

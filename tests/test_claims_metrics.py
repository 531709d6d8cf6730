"""The metric definitions of DESIGN.md section 3 (``cosim.metrics``) pinned on signals that sit at
their thresholds: the 10 Hz chattering cut-off probed on both sides against the analytic
Butterworth gain, the steady-state window's edge at 5 s, TV per second over the window's pairs,
IAE as a rectangle sum."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.study.metrics import CHATTER_CUTOFF_HZ, chattering_index, compute_metrics, highpass

H = 1e-3
N = 10000
T = np.arange(N) * H  # t_k = k h, as the runners compute it


def butterworth_hp_gain(f, fc=10.0, order=2, fs=1.0 / H):
    """|H(f)| of the digital Butterworth high-pass by the bilinear transform with pre-warping
    (what ``scipy.signal.butter(..., fs=fs)`` designs): ``1 / sqrt(1 + (w_c / w)^(2 order))``
    with ``w = tan(pi f / fs)``."""
    w, wc = math.tan(math.pi * f / fs), math.tan(math.pi * fc / fs)
    return 1.0 / math.sqrt(1.0 + (wc / w) ** (2 * order))


def test_cutoff_constant_is_10_hz():
    assert CHATTER_CUTOFF_HZ == 10.0


@pytest.mark.parametrize("f", [5.0, 7.0, 9.0, 10.0, 11.0, 14.0, 20.0])
def test_chattering_filter_gain_around_the_10_hz_cutoff(f):
    """RMS of a sine after filtfilt = amplitude / sqrt(2) * |H(f)|^2 (forward-backward squares
    the gain); measured in the middle of a 10 s record, over a whole number of periods."""
    amp = 2.0
    u = amp * np.sin(2 * np.pi * f * T + 0.3)
    mask = (T >= 2.0 - 1e-12) & (T < 8.0 - 1e-12)  # 6 s: whole periods for these frequencies
    got = chattering_index(u, H, mask)[0]
    want = amp / math.sqrt(2.0) * butterworth_hp_gain(f) ** 2
    assert got == pytest.approx(want, rel=2e-4), (f, got, want)


def test_chattering_filter_is_half_power_twice_at_10_hz():
    """At the cut-off one pass halves the power; forward-backward: amplitude x 1/2."""
    u = np.sin(2 * np.pi * 10.0 * T)
    hp = highpass(u, H)
    mid = slice(2000, 8000)
    assert np.sqrt(np.mean(hp[mid] ** 2)) == pytest.approx(0.5 / math.sqrt(2.0), rel=2e-4)


def test_steady_state_window_starts_at_5_s_inclusive():
    """Sample t = 5.0 (k = 5000) is in the window, t = 4.999 is not; rms/max/TV/chattering
    over the window see exactly the samples from 5.0 on."""
    e = np.zeros((N, 2))
    e[4999] = [100.0, -100.0]  # last sample before the window: must not count
    e[5000] = [3.0, -4.0]      # first sample of the window
    e[5001:] = [1.0, 2.0]
    u = np.zeros((N, 2))
    u[:5000] = 50.0            # the jump 50 -> 0 between t = 4.999 and 5.0 is outside
    u[5000:] = 0.0
    m = compute_metrics(T, e, u, H, ss_start=5.0)
    n_ss = 5000
    assert m["max_e_ss"] == [3.0, 4.0]
    assert m["rms_e_ss"] == pytest.approx([math.sqrt((9.0 + (n_ss - 1) * 1.0) / n_ss),
                                           math.sqrt((16.0 + (n_ss - 1) * 4.0) / n_ss)],
                                          rel=1e-14)
    assert m["tv_u_per_s_ss"] == [0.0, 0.0]
    assert m["tv_u"] == [50.0, 50.0]
    # a window start computed as 5000 * 1e-3 (or within 1e-9 h of it) is the same window
    m2 = compute_metrics(T, e, u, H, ss_start=5.0 + 0.5e-9 * H)
    assert m2 == m
    # one sample later is another window (4.999's neighbour 5.0 drops out)
    m3 = compute_metrics(T, e, u, H, ss_start=5.0 + H)
    assert m3["max_e_ss"] == [1.0, 2.0]


def test_tv_per_second_is_over_the_window_pairs_divided_by_its_length():
    """u = c t in the window: TV/s = c exactly (window length (n_ss - 1) h); pairs across the
    window edge do not count."""
    c = np.array([2.5, -7.0])
    u = np.outer(T, c)
    u[:5000] = 1e6 * np.sign(c)  # huge before the window
    m = compute_metrics(T, np.ones(N), u, H, ss_start=5.0)
    assert m["tv_u_per_s_ss"] == pytest.approx(np.abs(c).tolist(), rel=1e-12)
    # square wave in the window, period 2 h: |du| = 2 A each pair -> TV/s = 2 A / h
    u2 = np.zeros((N, 1))
    u2[5000::2] = 0.5
    u2[5001::2] = -0.5
    m2 = compute_metrics(T, np.ones(N), u2, H, ss_start=5.0)
    n_pairs = N - 5000 - 1
    assert m2["tv_u_per_s_ss"] == [pytest.approx(n_pairs * 1.0 / (n_pairs * H), rel=1e-14)]


def test_iae_is_a_rectangle_sum_and_rms_is_over_every_sample():
    e = np.column_stack([np.arange(N, dtype=float), np.full(N, -2.0)])
    m = compute_metrics(T, e, np.zeros(N), H, ss_start=5.0)
    # rectangle: h sum_k |e_k| (a trapezoid would be h (N - 1) / 2 smaller on joint 1)
    assert m["iae"][0] == pytest.approx(H * N * (N - 1) / 2, rel=1e-13)
    assert m["iae"][1] == pytest.approx(2.0 * N * H, rel=1e-13)
    assert m["rms_e"][0] == pytest.approx(math.sqrt((N - 1) * (2 * N - 1) / 6.0), rel=1e-13)
    assert m["rms_e"][1] == 2.0
    assert m["peak_u"] == [0.0]

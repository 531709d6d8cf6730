"""Tracking and control-effort metrics of the paper experiment (DESIGN.md section 3).

All metrics are per joint (lists over the columns of ``e`` / ``u``), computed from every control
period (never decimated data); integrals are rectangle sums over the periods.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["METRIC_KEYS", "chattering_index", "compute_metrics", "highpass"]

#: Keys of :func:`compute_metrics`, in table order.
METRIC_KEYS = (
    "rms_e",
    "rms_e_ss",
    "max_e_ss",
    "iae",
    "tv_u",
    "tv_u_per_s_ss",
    "peak_u",
    "chattering_ss",
)

#: Chattering high-pass: 2nd-order Butterworth, 10 Hz cut-off, applied forward-backward.
CHATTER_CUTOFF_HZ = 10.0
CHATTER_ORDER = 2


def _as_2d(name: str, a, n: int | None) -> np.ndarray:
    arr = np.asarray(a, dtype=float)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ValueError(f"{name} must have shape (N,) or (N, joints), got {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"{name} must have {n} rows (one per time sample), got {arr.shape[0]}")
    return arr


def highpass(u: np.ndarray, h: float, cutoff_hz: float = CHATTER_CUTOFF_HZ,
             order: int = CHATTER_ORDER) -> np.ndarray:
    """Zero-phase Butterworth high-pass of each column of ``u`` (``scipy.signal.filtfilt``).

    Parameters
    ----------
    u : (N,) or (N, k) array
        Samples at the period ``h``.
    h : float
        Sample period (s); the Nyquist frequency ``1 / (2 h)`` must exceed ``cutoff_hz``.
    cutoff_hz : float
        Cut-off frequency (Hz).
    order : int
        Filter order (forward-backward doubles the effective order).
    """
    from scipy.signal import butter, filtfilt  # here: importing this module stays cheap

    fs = 1.0 / h
    if not 0.0 < cutoff_hz < 0.5 * fs:
        raise ValueError(f"cutoff_hz must be in (0, {0.5 * fs}) Hz (Nyquist of h={h}), "
                         f"got {cutoff_hz}")
    b, a = butter(order, cutoff_hz, btype="highpass", fs=fs)
    arr = np.asarray(u, dtype=float)
    return filtfilt(b, a, arr, axis=0)


def chattering_index(u, h: float, mask: np.ndarray) -> list[float]:
    """RMS over the rows selected by ``mask`` of ``u`` high-passed over the whole record."""
    hp = highpass(_as_2d("u", u, None), h)
    return [float(v) for v in np.sqrt(np.mean(hp[mask] ** 2, axis=0))]


def compute_metrics(time, e, u, h: float, ss_start: float = 5.0) -> dict[str, list[float]]:
    """Per-joint metrics of one run (DESIGN.md section 3).

    Parameters
    ----------
    time : (N,) array
        Sample times ``t_k = k h`` (every control period).
    e : (N,) or (N, p) array
        Tracking error ``x_d(t_k) - x(t_k)``.
    u : (N,) or (N, k) array
        Control ``u_k`` (held over ``[t_k, t_k+1]``).
    h : float
        Control period (s), > 0.
    ss_start : float
        Start of the steady-state window (s).

    Returns
    -------
    dict
        Lists over the joints:

        ``rms_e``         sqrt(mean e_k^2) over all samples (the run ``[0, t_end]``)
        ``rms_e_ss``      sqrt(mean e_k^2) over the steady-state window
        ``max_e_ss``      max |e_k| over the steady-state window
        ``iae``           h * sum_k |e_k| over all samples (rectangle rule)
        ``tv_u``          sum_k |u_k+1 - u_k| over the run
        ``tv_u_per_s_ss`` sum of |u_k+1 - u_k| over pairs with both samples in the window,
                          divided by the window's length ``(n_ss - 1) h``
        ``peak_u``        max |u_k| over the run
        ``chattering_ss`` RMS over the window of u high-passed by a 2nd-order Butterworth at
                          10 Hz, forward-backward (``filtfilt``) over the whole record

    Notes
    -----
    The steady-state window is the samples with ``t_k >= ss_start`` (with a tolerance of
    ``1e-9 h`` so that ``t_k = 5.0`` computed as ``5000 * 1e-3`` is inside).
    """
    hh = float(h)
    if not (math.isfinite(hh) and hh > 0.0):
        raise ValueError(f"h must be > 0 (range (0, inf)), got {h!r}")
    t = np.asarray(time, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"time must be a 1-D array of >= 2 samples, got shape {t.shape}")
    n = t.size
    ee = _as_2d("e", e, n)
    uu = _as_2d("u", u, n)
    mask = t >= ss_start - 1e-9 * hh
    n_ss = int(mask.sum())
    if n_ss < 2:
        raise ValueError(f"ss_start={ss_start} leaves {n_ss} samples in the steady-state window "
                         f"(time ends at {t[-1]}); need >= 2")
    ae = np.abs(ee)
    du = np.abs(np.diff(uu, axis=0))
    pair_ss = mask[1:] & mask[:-1]
    window_len = (n_ss - 1) * hh

    def lst(a) -> list[float]:
        return [float(v) for v in a]

    return {
        "rms_e": lst(np.sqrt(np.mean(ee**2, axis=0))),
        "rms_e_ss": lst(np.sqrt(np.mean(ee[mask] ** 2, axis=0))),
        "max_e_ss": lst(ae[mask].max(axis=0)),
        "iae": lst(hh * ae.sum(axis=0)),
        "tv_u": lst(du.sum(axis=0)),
        "tv_u_per_s_ss": lst(du[pair_ss].sum(axis=0) / window_len),
        "peak_u": lst(np.abs(uu).max(axis=0)),
        "chattering_ss": chattering_index(uu, hh, mask),
    }

"""Type reduction of interval type-2 fuzzy systems with crisp consequents (eqs 3-4).

For crisp consequents ``theta`` and firing intervals ``[w_lower, w_upper]`` the type-reduced set is
``[y_l, y_r]`` with (eq. 4)

    y_l = min_{w in [w_lower, w_upper]} sum(theta w) / sum(w) = theta . xi_l
    y_r = max_{w in [w_lower, w_upper]} sum(theta w) / sum(w) = theta . xi_r

and the output is ``y = (y_l + y_r) / 2 = theta . xi`` with ``xi = (xi_l + xi_r) / 2`` (eqs 3, 6).
The optimum takes the upper firing for the rules with ``theta <= y_l`` and the lower firing for the
rest (left end), and the lower firing for ``theta <= y_r`` and the upper firing above (right end).

Ties (DESIGN.md section 2): a rule whose theta equals the end value counts as left of the switch
point (the largest optimal switch index at both ends). Every exact method below finds the end
values by its own published iteration and then builds the basis vectors with this one rule, so all
exact methods return the same ``xi``, not only the same ``y``. At ``theta = 0`` this gives
``xi = (w_upper / sum w_upper + w_lower / sum w_lower) / 2``.

Methods
-------
``"km"``          Karnik-Mendel iterations (Karnik & Mendel 2001).
``"ekm"``         Enhanced KM (Wu & Mendel 2009): better initial switch point, incremental sums.
``"eiasc"``       Enhanced iterative algorithm with stop condition (Wu & Nie 2011).
``"exhaustive"``  Every switch point at once with prefix sums (exact; no iteration).
``"nt"``          Nie-Tan closed form: ``xi = (w_lower + w_upper) / sum(w_lower + w_upper)``.
``"bmm"``         Biglarbegian-Melek-Mendel closed form with m = n = 1/2:
                  ``xi = (w_lower / sum w_lower + w_upper / sum w_upper) / 2`` (the upper term
                  alone when every lower firing is zero).
The closed forms return ``y_l = y_r = y`` and ``xi_l = xi_r = xi``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["type_reduce", "type_reduce_ends", "METHODS", "EXACT_METHODS"]

EXACT_METHODS = ("km", "ekm", "eiasc", "exhaustive")
METHODS = EXACT_METHODS + ("nt", "bmm")

# A rule whose theta is within this many ulps (of max |theta|) of an end value counts as tied.
_TIE_ULPS = 64.0


def type_reduce(w_lower, w_upper, theta, method: str = "km"):
    """Type-reduce crisp-consequent IT2 fuzzy systems (eqs 3-4).

    Parameters
    ----------
    w_lower, w_upper : array_like, shape ``(M,)`` or ``(B, M)``
        Lower and upper firing strengths, ``0 <= w_lower <= w_upper``, some upper one positive.
        Shape ``(M,)`` is shared by every row of ``theta``.
    theta : array_like, shape ``(M,)`` or ``(B, M)``
        Crisp consequents, one row per system.
    method : str
        One of :data:`METHODS` (see the module docstring).

    Returns
    -------
    y_l, y_r : float or ndarray ``(B,)``
        Ends of the type-reduced interval, with ``y_l == theta @ xi_l`` and ``y_r == theta @ xi_r``.
    xi_l, xi_r : ndarray ``(M,)`` or ``(B, M)``
        The basis vectors (fuzzy basis functions) of the two ends.

    Raises
    ------
    ValueError
        For mismatched shapes, non-finite values, negative firing, ``w_lower > w_upper``, all upper
        firings zero, or an unknown method; the message names the argument.
    """
    wl, wu, th, batched = _validated(w_lower, w_upper, theta, method)
    y_l, y_r, xi_l, xi_r, _ = _reduce(wl, wu, th, method)
    if not batched:
        return float(y_l[0]), float(y_r[0]), xi_l[0], xi_r[0]
    return y_l, y_r, xi_l, xi_r


def type_reduce_ends(w_lower, w_upper, theta, method: str = "km"):
    """The end values found by ``method`` and its iteration count, before the basis is built.

    Returns ``(y_l, y_r, iterations)`` with ``y_l, y_r`` of shape ``(B,)``; ``iterations`` is the
    number of passes of the method's main loop (the larger of the two ends, 0 for closed forms).
    Used by the benchmark to report the published algorithms' iteration counts.
    """
    wl, wu, th, _ = _validated(w_lower, w_upper, theta, method)
    if method in ("nt", "bmm"):
        y_l, _, _, _, n = _reduce(wl, wu, th, method)
        return y_l, y_l, n
    return _END_FINDERS[method](wl, wu, th)


def _validated(w_lower, w_upper, theta, method):
    if method not in METHODS:
        raise ValueError(f"method: expected one of {METHODS}, got {method!r}")
    th = np.asarray(theta, float)
    wl = np.asarray(w_lower, float)
    wu = np.asarray(w_upper, float)
    batched = th.ndim == 2 or wl.ndim == 2 or wu.ndim == 2
    if th.ndim not in (1, 2) or th.shape[-1] == 0:
        raise ValueError(f"theta: expected shape (M,) or (B, M) with M >= 1, got {th.shape}")
    m = th.shape[-1]
    for name, w in (("w_lower", wl), ("w_upper", wu)):
        if w.ndim not in (1, 2) or w.shape[-1] != m:
            raise ValueError(f"{name}: expected shape ({m},) or (B, {m}) to match theta "
                             f"{th.shape}, got {w.shape}")
    try:
        shape = np.broadcast_shapes(th.shape, wl.shape, wu.shape)
    except ValueError:
        raise ValueError(f"theta, w_lower, w_upper: batch sizes differ: {th.shape}, "
                         f"{wl.shape}, {wu.shape}") from None
    if len(shape) == 1:
        shape = (1, m)
    for name, a in (("theta", th), ("w_lower", wl), ("w_upper", wu)):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name}: expected finite values, got NaN or inf")
    if np.any(wl < 0):
        raise ValueError("w_lower: expected firing strengths >= 0, got a negative value")
    if np.any(wl > wu):
        raise ValueError("w_lower, w_upper: expected w_lower <= w_upper for every rule")
    wu_b = np.broadcast_to(wu, shape)
    if np.any(wu_b.sum(axis=-1) <= 0):
        raise ValueError("w_upper: expected at least one positive upper firing per system")
    return (np.broadcast_to(wl, shape), wu_b, np.broadcast_to(th, shape), batched)


def _reduce(wl, wu, th, method):
    """Unchecked core on ``(B, M)`` arrays: ``(y_l, y_r, xi_l, xi_r, iterations)``."""
    if method == "nt":
        w = wl + wu
        xi = w / w.sum(axis=-1, keepdims=True)
        y = np.einsum("bm,bm->b", th, xi)
        return y, y, xi, xi, 0
    if method == "bmm":
        su = wu.sum(axis=-1, keepdims=True)
        sl = wl.sum(axis=-1, keepdims=True)
        with np.errstate(divide="ignore", invalid="ignore"):
            xi = np.where(sl > 0, 0.5 * wl / sl + 0.5 * wu / su, wu / su)
        y = np.einsum("bm,bm->b", th, xi)
        return y, y, xi, xi, 0
    y_l, y_r, n = _END_FINDERS[method](wl, wu, th)
    bad = ~(np.isfinite(y_l) & np.isfinite(y_r))
    if bad.any():
        # A zero denominator met on the way (rules with zero lower firing): the iteration's
        # premise (positive weights) fails for these rows; enumerate their switch points instead.
        e_l, e_r, _ = _ends_exhaustive(wl[bad], wu[bad], th[bad])
        y_l, y_r = y_l.copy(), y_r.copy()
        y_l[bad], y_r[bad] = e_l, e_r
    xi_l, xi_r = basis_at_ends(wl, wu, th, y_l, y_r)
    return (np.einsum("bm,bm->b", th, xi_l), np.einsum("bm,bm->b", th, xi_r), xi_l, xi_r, n)


def basis_at_ends(wl, wu, th, y_l, y_r):
    """Basis vectors of the two ends from their values, with the tie rule of the module doc."""
    tol = _TIE_ULPS * np.finfo(float).eps * np.max(np.abs(th), axis=-1)
    left = th <= (y_l + tol)[:, None]
    right = th <= (y_r + tol)[:, None]
    w_l = np.where(left, wu, wl)
    w_r = np.where(right, wl, wu)
    s_l = w_l.sum(axis=-1)
    s_r = w_r.sum(axis=-1)
    if not (s_l.all() and s_r.all()):
        w_l, w_r = _revive_empty_rows(w_l, w_r, s_l, s_r, left, right, wu, th)
        s_l, s_r = w_l.sum(axis=-1), w_r.sum(axis=-1)
    return w_l / s_l[:, None], w_r / s_r[:, None]


def _revive_empty_rows(w_l, w_r, s_l, s_r, left, right, wu, th):
    """Rows whose tie-rule basis has no weight at all (every live rule at a zero lower firing).

    The largest valid switch index then moves one rule to its upper firing: at the left end the
    lowest rule right of the switch (first in the stable sort), at the right end the highest rule
    left of it (last in the stable sort). Only reachable with zero lower firings.
    """
    w_l, w_r = w_l.copy(), w_r.copy()
    rank = np.argsort(np.argsort(th, axis=-1, kind="stable"), axis=-1, kind="stable")
    for b in np.flatnonzero(s_l == 0):
        cand = ~left[b] & (wu[b] > 0)
        j = np.flatnonzero(cand)[np.argmin(rank[b, cand])]
        w_l[b, j] = wu[b, j]
    for b in np.flatnonzero(s_r == 0):
        cand = right[b] & (wu[b] > 0)
        j = np.flatnonzero(cand)[np.argmax(rank[b, cand])]
        w_r[b, j] = wu[b, j]
    return w_l, w_r


# --- end finders: each returns (y_l (B,), y_r (B,), iterations) -----------------------------------

def _ends_km(wl, wu, th):
    """Karnik-Mendel: start from the mid firing; switch at the current y until it settles.

    Written without sorting: "the rules up to the switch point" are the rules with
    ``theta <= y``, which is the switch point of the sorted formulation.
    """
    mid = 0.5 * (wl + wu)
    y0 = np.einsum("bm,bm->b", th, mid) / mid.sum(axis=-1)
    # Both ends in one (2B, M) problem: left takes w_upper below y, right takes w_lower below y.
    below_w = np.concatenate([wu, wl])
    above_w = np.concatenate([wl, wu])
    th2 = np.concatenate([th, th])
    y = np.concatenate([y0, y0])
    mask = th2 <= y[:, None]
    empty = np.zeros(y.shape, bool)
    n = 0
    for n in range(1, th.shape[-1] + 2):  # KM converges in at most M iterations
        w = np.where(mask, below_w, above_w)
        den = w.sum(axis=-1)
        empty |= den == 0
        with np.errstate(divide="ignore", invalid="ignore"):
            y = np.einsum("bm,bm->b", th2, w) / den
        new_mask = th2 <= y[:, None]
        if np.array_equal(new_mask, mask):
            break
        mask = new_mask
    if empty.any():
        y = np.where(empty, np.nan, y)  # the caller enumerates these rows
    b = th.shape[0]
    return y[:b], y[b:], n


def _ends_ekm(wl, wu, th):
    """Enhanced KM (Wu & Mendel 2009) on sorted consequents, vectorised over the batch.

    Initial switch points ``k = round(M / 2.4)`` (left) and ``round(M / 1.7)`` (right); each
    iteration moves the switch point to where the current y falls and updates the sums
    incrementally with the rules between the old and the new switch point.
    """
    order = np.argsort(th, axis=-1, kind="stable")
    t = np.take_along_axis(th, order, -1)
    lo = np.take_along_axis(wl, order, -1)
    up = np.take_along_axis(wu, order, -1)
    m = t.shape[-1]
    idx = np.arange(m)
    rows = np.arange(t.shape[0])

    def end(k0, first, second):
        # first: firing for rules j < k (1-based k rules), second: for the rest
        k = np.full(t.shape[0], k0)
        w = np.where(idx < k[:, None], first, second)
        a = np.einsum("bm,bm->b", t, w)
        b = w.sum(axis=-1)
        empty = b == 0
        with np.errstate(divide="ignore", invalid="ignore"):
            y = a / b
        n = 0
        for n in range(1, m + 2):
            k_new = np.clip((t <= y[:, None]).sum(axis=-1), 1, max(m - 1, 1))
            if np.array_equal(k_new, k):
                break
            # rules between the switch points swap from one firing to the other
            lo_k = np.minimum(k, k_new)[:, None]
            hi_k = np.maximum(k, k_new)[:, None]
            between = (idx >= lo_k) & (idx < hi_k)
            sgn = np.sign(k_new - k)[:, None]
            dw = np.where(between, sgn * (first - second), 0.0)
            a = a + np.einsum("bm,bm->b", t, dw)
            b = b + dw.sum(axis=-1)
            empty |= b == 0
            with np.errstate(divide="ignore", invalid="ignore"):
                y = a / b
            k = k_new
        return np.where(empty, np.nan, y), n

    if m == 1:
        y = t[rows, 0]
        return y, y, 0
    y_l, n_l = end(max(1, round(m / 2.4)), up, lo)
    y_r, n_r = end(max(1, round(m / 1.7)), lo, up)
    return y_l, y_r, max(n_l, n_r)


def _ends_eiasc(wl, wu, th):
    """EIASC (Wu & Nie 2011) on sorted consequents, vectorised over the batch.

    Left end: start with every rule at its lower firing and move rules to the upper firing from
    the left, one at a time, until ``y_l <= theta_{L+1}``. Right end: start at the lower firings and
    move rules to the upper firing from the right until ``y_r >= theta_R``.
    """
    order = np.argsort(th, axis=-1, kind="stable")
    t = np.take_along_axis(th, order, -1)
    lo = np.take_along_axis(wl, order, -1)
    up = np.take_along_axis(wu, order, -1)
    bsz, m = t.shape
    rows = np.arange(bsz)
    d = up - lo

    # left end
    a = np.einsum("bm,bm->b", t, lo)
    b = lo.sum(axis=-1)
    y_l = np.full(bsz, np.nan)
    active = np.ones(bsz, bool)
    n_l = 0
    for L in range(m):
        n_l = L + 1
        a = np.where(active, a + t[:, L] * d[:, L], a)
        b = np.where(active, b + d[:, L], b)
        with np.errstate(divide="ignore", invalid="ignore"):
            y = a / b
        nxt = t[:, L + 1] if L + 1 < m else np.full(bsz, np.inf)
        done = active & (y <= nxt)
        y_l = np.where(done, y, y_l)
        active &= ~done
        if not active.any():
            break

    # right end
    a = np.einsum("bm,bm->b", t, lo)
    b = lo.sum(axis=-1)
    y_r = np.full(bsz, np.nan)
    active = np.ones(bsz, bool)
    n_r = 0
    for R in range(m - 1, -1, -1):
        n_r = m - R
        a = np.where(active, a + t[:, R] * d[:, R], a)
        b = np.where(active, b + d[:, R], b)
        with np.errstate(divide="ignore", invalid="ignore"):
            y = a / b
        prev = t[:, R - 1] if R >= 1 else np.full(bsz, -np.inf)
        done = active & (y >= prev)
        y_r = np.where(done, y, y_r)
        active &= ~done
        if not active.any():
            break
    del rows
    return y_l, y_r, max(n_l, n_r)


def _ends_exhaustive(wl, wu, th):
    """Every switch point at once: prefix sums give y at each of the M + 1 switch points."""
    order = np.argsort(th, axis=-1, kind="stable")
    t = np.take_along_axis(th, order, -1)
    lo = np.take_along_axis(wl, order, -1)
    up = np.take_along_axis(wu, order, -1)
    zero = np.zeros((t.shape[0], 1))
    # S[L] = sum over the first L rules (L = 0..M)
    s_tu = np.concatenate([zero, np.cumsum(t * up, axis=-1)], axis=-1)
    s_tl = np.concatenate([zero, np.cumsum(t * lo, axis=-1)], axis=-1)
    s_u = np.concatenate([zero, np.cumsum(up, axis=-1)], axis=-1)
    s_l = np.concatenate([zero, np.cumsum(lo, axis=-1)], axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        # left: first L rules at upper firing, the rest at lower
        y_left = (s_tu + (s_tl[:, -1:] - s_tl)) / (s_u + (s_l[:, -1:] - s_l))
        # right: first R rules at lower firing, the rest at upper
        y_right = (s_tl + (s_tu[:, -1:] - s_tu)) / (s_l + (s_u[:, -1:] - s_u))
    y_l = np.nanmin(np.where(np.isfinite(y_left), y_left, np.nan), axis=-1)
    y_r = np.nanmax(np.where(np.isfinite(y_right), y_right, np.nan), axis=-1)
    return y_l, y_r, 1


_END_FINDERS = {"km": _ends_km, "ekm": _ends_ekm, "eiasc": _ends_eiasc,
                "exhaustive": _ends_exhaustive}

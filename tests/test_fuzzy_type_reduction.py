"""Type reduction against exact oracles: switch points enumerated in rationals, and pyit2fls."""

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fmu_controller.fuzzy import EXACT_METHODS, METHODS, type_reduce, type_reduce_ends


def oracle(w_lower, w_upper, theta):
    """Every switch point enumerated in exact rational arithmetic.

    Left end: the first L sorted rules at their upper firing, the rest at the lower; right end:
    the first R at the lower, the rest at the upper; L, R = 0..M. Ties: the largest optimal index.
    Returns floats ``(y_l, y_r, xi_l, xi_r)`` in the caller's rule order.
    """
    m = len(theta)
    order = sorted(range(m), key=lambda j: theta[j])  # stable, as the implementation's argsort
    t = [Fraction(float(theta[j])) for j in order]
    lo = [Fraction(float(w_lower[j])) for j in order]
    up = [Fraction(float(w_upper[j])) for j in order]

    def best(first, second, better):
        # prefix sums over the sorted rules: exact, so every switch point is evaluated exactly
        num = sum(ti * wi for ti, wi in zip(t, second))
        den = sum(second)
        best_y, best_k = None, None
        for k in range(m + 1):
            if k > 0:
                num += t[k - 1] * (first[k - 1] - second[k - 1])
                den += first[k - 1] - second[k - 1]
            if den == 0:
                continue
            y = num / den
            if best_y is None or better(y, best_y) or y == best_y:
                best_y, best_k = y, k
        w = [first[j] if j < best_k else second[j] for j in range(m)]
        s = sum(w)
        xi_sorted = [wj / s for wj in w]
        xi = np.empty(m)
        for pos, j in enumerate(order):
            xi[j] = float(xi_sorted[pos])
        return float(best_y), xi

    y_l, xi_l = best(up, lo, lambda a, b: a < b)
    y_r, xi_r = best(lo, up, lambda a, b: a > b)
    return y_l, y_r, xi_l, xi_r


def assert_matches_oracle(wl, wu, th, method):
    y_l, y_r, xi_l, xi_r = type_reduce(wl, wu, th, method)
    o_l, o_r, oxi_l, oxi_r = oracle(wl, wu, th)
    scale = max(np.max(np.abs(th)), np.finfo(float).tiny)
    assert abs(y_l - o_l) <= 1e-12 * scale
    assert abs(y_r - o_r) <= 1e-12 * scale
    np.testing.assert_allclose(xi_l, oxi_l, rtol=0, atol=1e-12)
    np.testing.assert_allclose(xi_r, oxi_r, rtol=0, atol=1e-12)


@st.composite
def it2_cases(draw, sizes=(1, 3, 9, 81)):
    m = draw(st.sampled_from(sizes))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    kind = draw(st.sampled_from(["generic", "ties", "degenerate", "zero_lower", "sparse"]))
    magnitude = 10.0 ** draw(st.floats(-6, 6))
    w_upper = rng.random(m)
    w_lower = w_upper * rng.random(m)
    theta = rng.normal(size=m) * magnitude
    if kind == "ties":
        theta = np.round(rng.normal(size=m) * 2) * magnitude
    elif kind == "degenerate":
        w_lower = w_upper.copy()
    elif kind == "zero_lower":
        w_lower[rng.random(m) < 0.5] = 0.0
    elif kind == "sparse":
        off = rng.random(m) < 0.4
        w_upper[off] = 0.0
        w_lower[off] = 0.0
        if not w_upper.any():
            w_upper[0] = 1.0
    return w_lower, w_upper, theta


@pytest.mark.parametrize("method", EXACT_METHODS)
@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=it2_cases())
def test_exact_methods_match_enumeration(method, case):
    assert_matches_oracle(*case, method)


@pytest.mark.parametrize("method", EXACT_METHODS)
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=it2_cases(sizes=(243,)))
def test_exact_methods_match_enumeration_243_rules(method, case):
    assert_matches_oracle(*case, method)


@pytest.mark.parametrize("method", EXACT_METHODS)
def test_zero_theta_gives_the_documented_basis(method):
    rng = np.random.default_rng(1)
    wu = rng.random(81)
    wl = wu * rng.random(81)
    y_l, y_r, xi_l, xi_r = type_reduce(wl, wu, np.zeros(81), method)
    assert y_l == 0.0 and y_r == 0.0
    expected = 0.5 * (wu / wu.sum() + wl / wl.sum())
    np.testing.assert_allclose(0.5 * (xi_l + xi_r), expected, rtol=0, atol=1e-15)


@pytest.mark.parametrize("method", METHODS)
def test_zero_width_interval_is_the_type1_result(method):
    rng = np.random.default_rng(2)
    w = rng.random(9)
    theta = rng.normal(size=9)
    y_l, y_r, xi_l, xi_r = type_reduce(w, w, theta, method)
    np.testing.assert_allclose(xi_l, w / w.sum(), atol=1e-15)
    np.testing.assert_allclose(xi_r, w / w.sum(), atol=1e-15)
    assert y_l == pytest.approx(theta @ (w / w.sum()), abs=1e-14)


@pytest.mark.parametrize("method", METHODS)
def test_single_rule(method):
    y_l, y_r, xi_l, xi_r = type_reduce([0.2], [0.7], [3.5], method)
    assert y_l == y_r == 3.5
    assert xi_l.tolist() == [1.0] and xi_r.tolist() == [1.0]


@pytest.mark.parametrize("method", METHODS)
def test_ends_are_theta_dot_basis(method):
    rng = np.random.default_rng(3)
    wu = rng.random((4, 27))
    wl = wu * rng.random((4, 27))
    th = rng.normal(size=(4, 27))
    y_l, y_r, xi_l, xi_r = type_reduce(wl, wu, th, method)
    np.testing.assert_allclose(y_l, np.einsum("bm,bm->b", th, xi_l), rtol=1e-15, atol=0)
    np.testing.assert_allclose(y_r, np.einsum("bm,bm->b", th, xi_r), rtol=1e-15, atol=0)
    assert np.all(y_l <= y_r + 1e-15)
    np.testing.assert_allclose(xi_l.sum(-1), 1.0, atol=1e-15)


def test_closed_forms():
    rng = np.random.default_rng(4)
    wu = rng.random(9)
    wl = wu * rng.random(9)
    th = rng.normal(size=9)
    y, y2, xi, xi2 = type_reduce(wl, wu, th, "nt")
    assert y == y2
    np.testing.assert_array_equal(xi, xi2)
    np.testing.assert_allclose(xi, (wl + wu) / (wl + wu).sum(), atol=1e-15)
    y, _, xi, _ = type_reduce(wl, wu, th, "bmm")
    np.testing.assert_allclose(xi, 0.5 * wl / wl.sum() + 0.5 * wu / wu.sum(), atol=1e-15)
    y, _, xi, _ = type_reduce(np.zeros(9), wu, th, "bmm")  # every lower firing zero
    np.testing.assert_allclose(xi, wu / wu.sum(), atol=1e-15)
    assert y == pytest.approx(th @ (wu / wu.sum()), abs=1e-15)


def test_batch_shapes_shared_and_per_row_firing():
    rng = np.random.default_rng(5)
    wu = rng.random(9)
    wl = wu * 0.5
    th = rng.normal(size=(4, 9))
    y_l, y_r, xi_l, xi_r = type_reduce(wl, wu, th)
    assert y_l.shape == (4,) and xi_l.shape == (4, 9)
    for b in range(4):
        yb = type_reduce(wl, wu, th[b])
        assert yb[0] == pytest.approx(y_l[b], abs=1e-15)
        np.testing.assert_allclose(yb[2], xi_l[b], atol=1e-15)
    wu_rows = rng.random((4, 3))
    y_l, _, xi_l, _ = type_reduce(wu_rows * 0.3, wu_rows, rng.normal(size=(4, 3)))
    assert y_l.shape == (4,) and xi_l.shape == (4, 3)
    y_l, _, xi_l, _ = type_reduce(wu_rows * 0.3, wu_rows, np.zeros(3))  # theta shared by rows
    assert xi_l.shape == (4, 3)


@pytest.mark.parametrize(
    "args, name",
    [
        (([0.5, 0.2], [0.4, 0.3], [1.0, 2.0]), "w_lower, w_upper"),
        (([-0.1, 0.2], [0.4, 0.3], [1.0, 2.0]), "w_lower"),
        (([0.0, 0.0], [0.0, 0.0], [1.0, 2.0]), "w_upper"),
        (([0.1, np.nan], [0.4, 0.3], [1.0, 2.0]), "w_lower"),
        (([0.1, 0.2], [0.4, np.inf], [1.0, 2.0]), "w_upper"),
        (([0.1, 0.2], [0.4, 0.3], [1.0, np.nan]), "theta"),
        (([0.1, 0.2, 0.3], [0.4, 0.3, 0.5], [1.0, 2.0]), "w_lower"),
        ((np.full((2, 2), 0.1), np.full((2, 2), 0.3), np.ones((3, 2))), "batch sizes"),
        (([0.1, 0.2], [0.4, 0.3], []), "theta"),
    ],
)
def test_bad_input_names_the_argument(args, name):
    with pytest.raises(ValueError, match=name):
        type_reduce(*args)
    with pytest.raises(ValueError, match="method"):
        type_reduce([0.1], [0.2], [1.0], method="centroid")


def test_iteration_counts_are_reported():
    rng = np.random.default_rng(6)
    wu = rng.random(81)
    th = rng.normal(size=81)
    for method in ("km", "ekm", "eiasc"):
        y_l, y_r, n = type_reduce_ends(wu * 0.5, wu, th, method)
        assert 1 <= n <= 82
        ref = type_reduce(wu * 0.5, wu, th, "exhaustive")
        assert y_l[0] == pytest.approx(ref[0], abs=1e-13)
        assert y_r[0] == pytest.approx(ref[1], abs=1e-13)


def test_against_pyit2fls_km_for_theta_of_order_one():
    """pyit2fls's KM stops at an absolute tolerance of 1e-6: an oracle only for theta ~ 1."""
    from pyit2fls import KM_algorithm

    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(300):
        m = int(rng.choice([3, 9, 81]))
        wu = rng.random(m) + 0.01
        wl = wu * rng.random(m)
        th = rng.uniform(-2, 2, size=m)
        intervals = np.column_stack([th, th, wl, wu])
        ref_l, ref_r = KM_algorithm(intervals)
        y_l, y_r, _, _ = type_reduce(wl, wu, th, "km")
        worst = max(worst, abs(y_l - ref_l), abs(y_r - ref_r))
    assert worst < 1e-5

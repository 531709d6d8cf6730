"""Membership functions, grid firing and the adaptive fuzzy system."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fmu_controller.fuzzy import (
    AdaptiveFuzzySystem,
    GaussianMeanPartition,
    GridRuleBase,
    gaussian_partition,
    make_partition,
    triangular_partition,
)


def test_gaussian_grades_match_pyit2fls():
    from pyit2fls import gauss_uncert_std_lmf, gauss_uncert_std_umf

    r = np.pi / 2
    part = gaussian_partition(r)
    xs = np.linspace(-r, r, 41)
    for s, c in enumerate(part.centers):
        params = [c, 0.3 * r, 0.5 * r, 1.0]
        lo = gauss_uncert_std_lmf(xs, params)
        up = gauss_uncert_std_umf(xs, params)
        ours = np.array([part.grades(x)[:, s] for x in xs])
        np.testing.assert_allclose(ours[:, 0], lo, rtol=1e-14)
        np.testing.assert_allclose(ours[:, 1], up, rtol=1e-14)


@pytest.mark.parametrize("family", ["gauss_std", "gauss_mean", "triangular"])
@pytest.mark.parametrize("it2", [True, False])
def test_partitions_bound_lower_by_upper(family, it2):
    part = make_partition(family, 1.0, 3, it2=it2)
    for x in np.linspace(-1, 1, 101):
        g = part.grades(x)
        assert g.shape == (2, 3)
        assert np.all(g >= 0) and np.all(g <= 1)
        assert np.all(g[0] <= g[1] + 1e-15)
        if not it2:
            np.testing.assert_allclose(g[0], g[1], atol=1e-15)


def test_gaussian_mean_upper_is_one_between_means():
    part = GaussianMeanPartition(-1, 1, (0.0,), (0.2,), (0.3,))
    assert part.grades(0.1)[1, 0] == 1.0
    assert part.grades(0.5)[1, 0] < 1.0


def test_triangular_crosses_at_half():
    part = triangular_partition(1.0, 3, fou=None)
    np.testing.assert_allclose(part.grades(0.5)[0], [0.0, 0.5, 0.5], atol=1e-15)


@settings(max_examples=60, deadline=None)
@given(
    x=st.lists(st.floats(-3, 3), min_size=4, max_size=4),
    family=st.sampled_from(["gauss_std", "gauss_mean", "triangular"]),
)
def test_vectorised_firing_matches_rule_loop(x, family):
    rb = GridRuleBase([make_partition(family, r) for r in (np.pi / 2, np.pi / 2, 1.0, 2.0)])
    lo, up, _ = rb.firing(np.array(x))
    lo_ref, up_ref = rb.firing_loop(np.array(x))
    np.testing.assert_allclose(lo, lo_ref, rtol=1e-13, atol=1e-300)
    np.testing.assert_allclose(up, up_ref, rtol=1e-13, atol=1e-300)


def test_firing_rule_order_and_clipping():
    rb = GridRuleBase([gaussian_partition(1.0), gaussian_partition(2.0)])
    lo, up, n_clipped = rb.firing(np.array([5.0, -0.5]))
    assert n_clipped == 1
    lo_edge, up_edge, _ = rb.firing(np.array([1.0, -0.5]))
    np.testing.assert_array_equal(up, up_edge)
    # rule j = 3 * (set of input 1) + (set of input 2): the last set of input 1 fires most
    assert np.argmax(up) // 3 == 2
    batch_lo, batch_up, _ = rb.firing(np.array([[1.0, -0.5], [0.0, 0.0]]))
    np.testing.assert_array_equal(batch_up[0], up_edge)


def test_firing_shape_error():
    rb = GridRuleBase([gaussian_partition(1.0)] * 2)
    with pytest.raises(ValueError, match="x: expected shape"):
        rb.firing(np.zeros(3))


def test_bad_partition_parameters():
    with pytest.raises(ValueError, match="universe"):
        gaussian_partition(1.0).__class__(1.0, -1.0, (0.0,), (0.1,), (0.2,))
    with pytest.raises(ValueError, match="sigma"):
        gaussian_partition(1.0).__class__(-1.0, 1.0, (0.0,), (0.3,), (0.2,))
    with pytest.raises(ValueError, match="family"):
        make_partition("bell", 1.0)
    with pytest.raises(ValueError, match="radius"):
        gaussian_partition(0.0)


@pytest.mark.parametrize("interval", [True, False])
def test_adaptive_system_constant_theta_outputs_constant(interval):
    rb = GridRuleBase([gaussian_partition(np.pi / 2)] * 2)
    afs = AdaptiveFuzzySystem(rb, 4, theta0=[2.0, 0.0, 0.0, 6.0], interval=interval)
    y, xi, _ = afs.evaluate(np.array([0.3, -1.0]))
    np.testing.assert_allclose(y, [2.0, 0.0, 0.0, 6.0], atol=1e-14)
    assert xi.shape == (4, 9)
    np.testing.assert_allclose(xi.sum(-1), 1.0, atol=1e-15)


def test_adaptive_system_matches_type_reduce():
    from fmu_controller.fuzzy import type_reduce

    rng = np.random.default_rng(8)
    rb = GridRuleBase([gaussian_partition(np.pi / 2)] * 4)
    afs = AdaptiveFuzzySystem(rb, 2, theta0=rng.normal(size=(2, 81)))
    x = rng.uniform(-2, 2, size=4)
    y, xi, _ = afs.evaluate(x)
    lo, up, _ = rb.firing(x)
    y_l, y_r, xi_l, xi_r = type_reduce(lo, up, afs.theta)
    np.testing.assert_allclose(y, 0.5 * (y_l + y_r), rtol=1e-14)
    np.testing.assert_allclose(xi, 0.5 * (xi_l + xi_r), rtol=1e-14)


def test_adaptive_system_theta0_shape_error():
    rb = GridRuleBase([gaussian_partition(1.0)])
    with pytest.raises(ValueError, match="theta0"):
        AdaptiveFuzzySystem(rb, 2, theta0=np.zeros((2, 4)))

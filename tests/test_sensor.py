"""The sensor model (noise, quantisation, delay) and its use in the in-process loop."""

import math

import numpy as np
import pytest

from cosim.study.inprocess import run_closed_loop
from fmu_plant.arm import ArmParams
from fmu_plant.sensor import Sensor, SensorParams


def test_noise_statistics_within_sampling_bounds():
    n, std = 20000, 0.01
    sen = Sensor(SensorParams(noise_std=(0.0, std, 2 * std, 0.0), seed=7))
    x = [0.3, -0.2, 1.0, 2.0]
    y = np.array([sen.measure(x) for _ in range(n)])
    np.testing.assert_array_equal(y[:, 0], 0.3)   # channels without noise are exact
    np.testing.assert_array_equal(y[:, 3], 2.0)
    for c, s in ((1, std), (2, 2 * std)):
        err = y[:, c] - x[c]
        assert abs(err.mean()) < 4 * s / math.sqrt(n)               # mean: 4 sigma of the mean
        assert abs(err.std(ddof=1) - s) < 4 * s / math.sqrt(2 * n)  # std: 4 sigma of the std
    # channels are independent of each other
    assert abs(np.corrcoef(y[:, 1], y[:, 2])[0, 1]) < 4 / math.sqrt(n)


def test_seed_reproducible_and_channels_separate():
    p = SensorParams(noise_std=(1e-3, 1e-3, 1e-3, 1e-3), seed=11)
    s1, s2 = Sensor(p), Sensor(p)
    ya = [s1.measure([0.1, 0.2, 0.3, 0.4]) for _ in range(100)]
    yb = [s2.measure([0.1, 0.2, 0.3, 0.4]) for _ in range(100)]
    assert ya == yb                                      # bit-identical
    s1.reset()
    assert [s1.measure([0.1, 0.2, 0.3, 0.4]) for _ in range(100)] == ya
    other = Sensor(SensorParams(noise_std=(1e-3, 1e-3, 1e-3, 1e-3), seed=12))
    assert [other.measure([0.1, 0.2, 0.3, 0.4]) for _ in range(100)] != ya
    # a channel's noise does not depend on the other channels' settings
    only3 = Sensor(SensorParams(noise_std=(0.0, 0.0, 1e-3, 0.0), seed=11))
    y3 = [only3.measure([0.1, 0.2, 0.3, 0.4]) for _ in range(100)]
    assert [r[2] for r in y3] == [r[2] for r in ya]


def test_delay_is_exact_in_whole_samples():
    sen = Sensor(SensorParams(delay=3))
    out = [sen.measure([k, -k, 2 * k, 0.5]) for k in range(8)]
    expect = [[0, 0, 0, 0.5]] * 3 + [[k, -k, 2 * k, 0.5] for k in range(5)]
    assert out == [[float(v) for v in r] for r in expect]
    zero = Sensor(SensorParams())
    assert zero.measure([1.0, 2.0, 3.0, 4.0]) == [1.0, 2.0, 3.0, 4.0]


def test_quantisation_rounds_to_the_step():
    sen = Sensor(SensorParams(quantum=(0.01, 0.0, 0.25, 0.25)))
    assert sen.measure([0.01234, 0.01234, 0.3, -0.38]) == pytest.approx(
        [0.01, 0.01234, 0.25, -0.5], abs=1e-15)
    # noise then quantisation: every output is on the grid
    sen = Sensor(SensorParams(noise_std=(0.1, 0.0, 0.0, 0.0), quantum=(0.05, 0.0, 0.0, 0.0)))
    vals = [sen.measure([0.0, 0, 0, 0])[0] for _ in range(200)]
    assert all(abs(v / 0.05 - round(v / 0.05)) < 1e-9 for v in vals)
    assert len(set(vals)) > 3


@pytest.mark.parametrize("kw, field", [
    ({"noise_std": (0.1, -1.0, 0.0, 0.0)}, "noise_std"),
    ({"noise_std": (0.1, 0.0)}, "noise_std"),
    ({"quantum": (math.nan, 0.0, 0.0, 0.0)}, "quantum"),
    ({"delay": -1}, "delay"),
    ({"delay": 1.5}, "delay"),
    ({"seed": -3}, "seed"),
])
def test_bad_parameters_name_the_field(kw, field):
    with pytest.raises(ValueError, match=f"^{field}: expected"):
        SensorParams(**kw)


def test_measure_checks_the_length():
    with pytest.raises(ValueError, match="^x: expected 4 values"):
        Sensor().measure([0.0, 1.0])


def test_in_process_loop_with_an_inactive_sensor_is_bit_identical():
    arm = ArmParams(coriolis="paper")
    plain = run_closed_loop("FSTC", arm, h=1e-3, t_end=0.5)
    idle = run_closed_loop("FSTC", arm, h=1e-3, t_end=0.5, sensor=SensorParams())
    np.testing.assert_array_equal(plain.table(), idle.table())
    assert idle.meta["sensor"]["delay"] == 0


def test_in_process_loop_feeds_the_measurement_and_records_the_truth():
    arm = ArmParams(coriolis="paper")
    p = SensorParams(delay=2)
    tr = run_closed_loop("FSTC", arm, h=1e-3, t_end=0.3, sensor=p)
    # e is the true error, s the controller's (from the measurement two samples old)
    np.testing.assert_array_equal(tr.e, tr.q_ref - tr.q)
    k = 100
    lam = np.array([5.0, 6.0])
    s_from_delayed = (tr.dq_ref[k] - tr.dq[k - 2]) + lam * (tr.q_ref[k] - tr.q[k - 2])
    np.testing.assert_allclose(tr.s[k], s_from_delayed, rtol=1e-12)
    noisy1 = run_closed_loop("FSTC", arm, h=1e-3, t_end=0.3,
                             sensor=SensorParams.velocity_noise(1e-3, seed=5))
    noisy2 = run_closed_loop("FSTC", arm, h=1e-3, t_end=0.3,
                             sensor=Sensor(SensorParams.velocity_noise(1e-3, seed=5)))
    np.testing.assert_array_equal(noisy1.table(), noisy2.table())
    with pytest.raises(TypeError, match="^sensor: expected"):
        run_closed_loop("FSTC", arm, h=1e-3, t_end=0.01, sensor={"delay": 1})

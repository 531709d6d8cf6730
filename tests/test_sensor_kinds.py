"""Both kinds of the Sensor FMU measure the same: one table of cases (``SENSOR_CASES`` of
``_fmu_scenarios.py``: noise on every channel, quantisation with exact ties and signs, delays,
the largest FMI seed) run under fmpy against the pythonfmu Sensor and the native (C) Sensor,
every measurement compared bit for bit with each other and with the numpy
:class:`fmu_plant.sensor.Sensor` in this process; FMU states (rollback, serialized copy)
continue the same; one table of measurements both refuse (``SENSOR_REFUSALS``) with numpy's
message and the same statuses."""

from __future__ import annotations

import math

import pytest
from _fmu_scenarios import ARM_X, SENSOR_CASES, SENSOR_REFUSALS, sensor_inputs
from _fmu_support import built_fmus, run_scenario
from _native_support import native_fmus

from fmu_plant.sensor import Sensor, SensorParams

pytestmark = pytest.mark.fmu

NOISE = ("noise_q[1]", "noise_q[2]", "noise_dq[1]", "noise_dq[2]")
QUANTUM = ("quantum_q[1]", "quantum_q[2]", "quantum_dq[1]", "quantum_dq[2]")


def _sensor(params: dict) -> Sensor:
    """The numpy Sensor of the FMU parameters ``params`` (the others at their defaults)."""
    return Sensor(SensorParams(noise_std=tuple(params.get(k, 0.0) for k in NOISE),
                               quantum=tuple(params.get(k, 0.0) for k in QUANTUM),
                               delay=params.get("delay", 0), seed=params.get("seed", 0)))


def _inprocess(params: dict, n: int) -> list[list[str]]:
    sensor = _sensor(params)
    return [[v.hex() for v in sensor.measure(sensor_inputs(k))] for k in range(n)]


def _both_kinds(scenario: str) -> dict[str, dict]:
    """The cases of ``scenario`` run on the pythonfmu Sensor and on the native one."""
    return {"pythonfmu": run_scenario(scenario, fmu_dir=built_fmus())["cases"],
            "native": run_scenario(scenario, fmu_dir=native_fmus() / "native")["cases"]}


@pytest.fixture(scope="module")
def kinds() -> dict[str, dict]:
    return _both_kinds("sensor_kinds")


@pytest.mark.parametrize("case", list(SENSOR_CASES))
def test_both_kinds_measure_what_numpy_measures(kinds, case):
    params, n = SENSOR_CASES[case]
    expected = _inprocess(params, n)
    for kind, cases in kinds.items():
        got = cases[case]
        assert got["rows"] == expected, (kind, case, next(
            (k, g, e) for k, (g, e) in enumerate(zip(got["rows"], expected)) if g != e))
        assert got["rollback_same"] and got["copy_same"], (kind, case)


def test_the_table_exercises_what_it_claims():
    """The cases hold exact ties of the quantisation (rounded half to even), inputs that
    quantise to -0 (measured +0, as Python's round gives), a delay and noise everywhere."""
    params, n = SENSOR_CASES["quantisation ties and signs"]
    steps = [params[k] for k in QUANTUM]
    rows = [[float.fromhex(v) for v in r] for r in _inprocess(params, n)]
    ties = [(c, k) for k in range(n) for c in range(4)
            if (sensor_inputs(k)[c] / steps[c]) % 1.0 == 0.5]
    assert {c for c, _ in ties} >= {0, 2}, ties
    assert all(rows[k][c] == steps[c] * round(sensor_inputs(k)[c] / steps[c]) for c, k in ties)
    assert any(rows[k][c] != sensor_inputs(k)[c] + steps[c] / 2 for c, k in ties)  # to even
    minus = [(c, k) for k in range(n) for c in range(4)
             if -steps[c] / 2 < sensor_inputs(k)[c] < 0.0]
    assert minus and all(math.copysign(1.0, rows[k][c]) > 0 and rows[k][c] == 0.0
                         for c, k in minus)
    long = _inprocess(*SENSOR_CASES["long delay"])
    assert long[:251] == [long[0]] * 251 and long[251] != long[0]
    noisy = _inprocess(*SENSOR_CASES["noise on every channel"])
    assert all(float.fromhex(noisy[k][c]) != sensor_inputs(k)[c] for k in range(50)
               for c in range(len(ARM_X)))


def test_the_fmi3_sensor_measures_the_same():
    """The native FMI 3.0 Sensor (its own glue, the same model file) under fmpy's
    simulate_fmu, the true state held: numpy's measurements, bit for bit."""
    from fmpy import simulate_fmu

    params, _ = SENSOR_CASES["noise, quantisation, delay"]
    x = sensor_inputs(5)
    res = simulate_fmu(str(native_fmus() / "native-fmi3" / "Sensor.fmu"),
                       start_values={**params, **dict(zip(ARM_X, x))}, stop_time=0.2,
                       step_size=1e-3, output_interval=1e-3,
                       output=["q_meas[1]", "q_meas[2]", "dq_meas[1]", "dq_meas[2]"])
    sensor = _sensor(params)
    expected = [[v.hex() for v in sensor.measure(x)] for _ in range(len(res))]
    got = [[float(row[n]).hex() for n in ("q_meas[1]", "q_meas[2]", "dq_meas[1]",
                                          "dq_meas[2]")] for row in res]
    assert len(got) == 201 and got == expected


@pytest.fixture(scope="module")
def refusals() -> dict[str, dict]:
    return _both_kinds("sensor_refusals")


@pytest.mark.parametrize("case", list(SENSOR_REFUSALS))
def test_both_kinds_refuse_what_numpy_refuses(refusals, case):
    """A measurement that overflows (the quotient of a quantisation; noise or a quantisation
    beyond the largest double, which a delay would otherwise hold and publish later) fails
    the call that measures it: fmi2Error at initialization, fmi2Discard in a step (then
    latched), with numpy's message."""
    params, rows = SENSOR_REFUSALS[case]
    sensor = _sensor(params)
    for x in rows[:-1]:
        sensor.measure(x)
    with pytest.raises(ValueError) as exc:
        sensor.measure(rows[-1])
    prefix = "initialization failed: " if len(rows) == 1 else "t = 0.0: "
    want = [0] * (len(rows) - 1) + ([3, 3] if len(rows) == 1 else [2, 2])
    for kind, cases in refusals.items():
        got = cases[case]
        assert got["statuses"] == want, (kind, got)
        assert any(m.endswith(prefix + str(exc.value)) or prefix + str(exc.value) + ";" in m
                   for m in got["messages"]), (kind, got["messages"])

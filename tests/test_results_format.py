"""The vectorised CSV writer of results: every float comes back bit for bit (random bit
patterns over the whole range, subnormals, the extremes, signed zeros, nan and inf), integers
and Booleans as integers, the files readable by fmpy and by this project's readers."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.engine.results import format_csv_rows, format_floats, read_csv, write_csv

EDGES = [0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 2.225073858507201e-308,
         1.7976931348623157e308, -1.7976931348623157e308, 1e16, 1e17, 1e-16, 9007199254740993.0,
         0.1, 0.2, 0.3, 1e-3, 3e-3, 1.0, -1.0, 123456789.0, 9.999999999999999e22, 1e23,
         np.nextafter(1.0, 2.0), np.nextafter(1.0, 0.0), np.nextafter(1e16, 0.0)]


def _texts(m: np.ndarray) -> list[str]:
    return [r.tobytes().replace(b"\0", b"").decode() for r in m]


def _roundtrips(x: np.ndarray) -> np.ndarray:
    back = np.array([float(t) for t in _texts(format_floats(x))])
    return (back.view(np.int64) == x.view(np.int64)) | (np.isnan(back) & np.isnan(x))


def test_random_bit_patterns_round_trip_exactly():
    rng = np.random.default_rng(20)
    bits = rng.integers(0, 2**63, 200_000, dtype=np.int64)
    bits[::2] |= np.int64(-2**63)  # negative half
    x = bits.view(np.float64)
    x = x[np.isfinite(x)]
    assert x.size > 190_000 and np.sum((x != 0) & (np.abs(x) < 2.2250738585072014e-308)) > 10
    assert _roundtrips(x).all()


def test_every_decade_and_the_edges_round_trip_exactly():
    rng = np.random.default_rng(3)
    decades = rng.uniform(1, 10, 20_000) * 10.0 ** rng.integers(-323, 308, 20_000)
    x = np.concatenate([np.array(EDGES, float), decades, -decades,
                        rng.standard_normal(50_000), np.arange(20_000) * 1e-3])
    x = x[np.isfinite(x)]
    assert _roundtrips(x).all()


def test_special_values_and_layout():
    x = np.array([0.0, -0.0, np.nan, np.inf, -np.inf, 1e-3, -2.5, 1e100])
    assert _texts(format_floats(x)) == ["0.0", "-0.0", "nan", "inf", "-inf", "1.0e-03",
                                        "-2.5e+00", "1.0e+100"]
    assert _texts(format_floats(np.array([0.1]))) == ["1.0000000000000001e-01"]


def test_rows_mix_floats_integers_and_booleans():
    body = format_csv_rows([np.array([0.5, -1.25]), np.array([3, -7], np.int32),
                            np.array([True, False])])
    assert body == b"5.0e-01,3,1\n-1.25e+00,-7,0\n"
    assert format_csv_rows([]) == b""
    assert format_csv_rows([np.array([], float)]) == b""


@pytest.mark.parametrize("rows", [1, 3, 70_000])  # 70,000 rows: more than one chunk
def test_write_csv_reads_back_bit_for_bit(tmp_path, rows):
    from fmpy.util import read_csv as fmpy_read_csv

    rng = np.random.default_rng(rows)
    data = np.zeros(rows, dtype=[("time", float), ("A.x", float), ("A.n", np.int32),
                                 ("A.b", np.bool_)])
    data["time"] = np.arange(rows) * 1e-3
    data["A.x"] = rng.standard_normal(rows) * 10.0 ** rng.integers(-300, 300, rows)
    data["A.n"] = rng.integers(-5, 5, rows)
    data["A.b"] = rng.integers(0, 2, rows).astype(bool)
    p = write_csv(tmp_path / "r.csv", data, partial="stopped early" if rows == 3 else None)
    back = read_csv(p)
    for name in ("time", "A.x"):
        assert back[name].view(np.int64).tolist() == data[name].view(np.int64).tolist()
    assert back["A.n"].tolist() == data["A.n"].tolist()
    assert back["A.b"].tolist() == data["A.b"].astype(float).tolist()
    if rows == 1:  # fmpy's reader (it does not take the '# partial' line)
        f = fmpy_read_csv(str(p))
        np.testing.assert_array_equal(f["A.x"], data["A.x"])

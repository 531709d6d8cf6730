"""FMI 3.0 types under the master, on a small C FMU (``tests/fmus/c_fmi3``): Float64, Int32
and Boolean connections and records (an FMI 3.0 Boolean is a C ``bool``, FMI 2.0's an
``int``), Int32/Boolean/String parameters and a Float64 array parameter, ``Discard`` and
``terminateSimulation`` from ``fmi3DoStep`` with the rows before kept."""

from __future__ import annotations

import inspect
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim.engine.master import Master, MasterError
from cosim.engine.ssp import Connection, System, read_system, write_ssp

SRC = Path(__file__).resolve().parent / "fmus" / "c_fmi3"
IMPLEMENTED = {"fmi3GetVersion", "fmi3InstantiateCoSimulation", "fmi3FreeInstance",
               "fmi3EnterInitializationMode", "fmi3ExitInitializationMode", "fmi3Terminate",
               "fmi3GetFloat64", "fmi3SetFloat64", "fmi3GetInt32", "fmi3SetInt32",
               "fmi3GetBoolean", "fmi3SetBoolean", "fmi3GetString", "fmi3SetString",
               "fmi3DoStep"}


@pytest.fixture(scope="module")
def fmu3(tmp_path_factory) -> Path:
    """Compile the test FMU (-Wall -Wextra -Werror); every FMI 3.0 function fmpy binds and
    the FMU does not implement is a stub returning fmi3Error."""
    import fmpy
    from fmpy.fmi3 import _FMU3

    work = tmp_path_factory.mktemp("c_fmi3")
    names = sorted(n for n, _ in inspect.getmembers(_FMU3) if n.startswith("fmi3"))
    stubs = work / "stubs.c"
    stubs.write_text("".join(f'__attribute__((visibility("default"))) int {n}(void) '
                             "{ return 3; }\n" for n in names if n not in IMPLEMENTED))
    so = work / "cosim_c_types3.so"
    subprocess.run(["gcc", "-std=c99", "-shared", "-fPIC", "-O2", "-Wall", "-Wextra", "-Werror",
                    "-fvisibility=hidden", "-I", str(Path(fmpy.__file__).parent / "c-code"),
                    str(SRC / "cosim_c_types3.c"), str(stubs), "-o", str(so)],
                   check=True, capture_output=True, text=True, timeout=120)
    fmu = work / "Types3.fmu"
    with zipfile.ZipFile(fmu, "w") as zf:
        zf.write(SRC / "modelDescription.xml", "modelDescription.xml")
        zf.write(so, "binaries/x86_64-linux/cosim_c_types3.so")
    return fmu


def _pair(fmu3: Path, **params) -> System:
    return System(name="t3", components={"A": fmu3, "B": fmu3},
                  connections=[Connection("A", "on", "B", "b_in"),
                               Connection("A", "count", "B", "i_in"),
                               Connection("A", "y", "B", "u")],
                  parameters=params)


def test_int32_and_boolean_travel_between_fmi3_components(fmu3):
    r = Master(_pair(fmu3, **{"A.flag": True}), step=0.1).run(stop_time=1.0)
    assert r.ok, r.error
    d = r.data
    assert d["A.on"].dtype == np.bool_ and d["A.count"].dtype == np.int32
    assert list(d["A.count"]) == list(range(11))
    on = np.array([True] + [(k % 2 == 1) != True for k in range(1, 11)])  # noqa: E712
    assert np.array_equal(d["A.on"], on)
    # A steps first (sampled-data outputs): B's echo of its inputs in the same period
    assert np.array_equal(d["B.echo_b"][1:], d["A.on"][1:])
    assert np.array_equal(d["B.echo_i"][1:], d["A.count"][1:])
    np.testing.assert_array_equal(d["B.y"][1:], 6.0 * d["A.y"][1:])  # B.flag false, n 0


def test_jacobi_delays_booleans_and_integers_one_period(fmu3):
    r = Master(_pair(fmu3, **{"A.flag": True}), step=0.1, algorithm="jacobi").run(stop_time=1.0)
    assert r.ok, r.error
    d = r.data
    assert np.array_equal(d["B.echo_i"][2:], d["A.count"][1:-1])
    assert np.array_equal(d["B.echo_b"][2:], d["A.on"][1:-1])


def test_array_int32_boolean_string_parameters(fmu3, tmp_path):
    params = {"A.gains": [0.5, 0.25, 0.25], "A.n": 7, "A.flag": "true", "A.label": "hello",
              "B.gains": "1, 1, 1", "B.n": "-2"}
    r = Master(_pair(fmu3), step=0.1).run(stop_time=0.3, params=params)
    assert r.ok, r.error
    d = r.data
    assert d["A.label_len"][-1] == 5 and d["B.label_len"][-1] == 1
    assert d["A.y"][-1] == 1.0 * 0.0 + 7 + 1  # u = 0: n + flag
    assert d["B.y"][-1] == 3.0 * d["A.y"][-2] - 2  # sum(B.gains) u + n, u = A.y of the period
    with pytest.raises(MasterError, match=r"parameter A.gains: 2 values given, the array has 3"):
        Master(_pair(fmu3), step=0.1).run(stop_time=0.3, params={"A.gains": [1, 2]})
    with pytest.raises(MasterError, match=r"parameter A.gains\[2\] = 'nan': must be finite"):
        Master(_pair(fmu3), step=0.1).run(stop_time=0.3, params={"A.gains": [1, "nan", 2]})
    with pytest.raises(MasterError, match=r"A.n = 5000: out of the declared range"):
        Master(_pair(fmu3), step=0.1).run(stop_time=0.3, params={"A.n": 5000})
    with pytest.raises(MasterError, match=r"A.n = 3000000000: out of the Int32 range"):
        Master(_pair(fmu3), step=0.1).run(stop_time=0.3, params={"A.n": 3_000_000_000})
    # scalar parameters of every type go through an SSP and back
    ssp = write_ssp(tmp_path / "t3.ssp", _pair(fmu3, **{"A.n": 3, "A.flag": True,
                                                          "A.label": "abc"}))
    sysm = read_system(ssp)
    assert sysm.parameters == {"A.n": 3, "A.flag": True, "A.label": "abc"}
    assert Master(ssp, step=0.1).run(stop_time=0.2).data["A.label_len"][-1] == 3


def test_array_variables_are_not_recorded(fmu3):
    with pytest.raises(MasterError, match="record: A.gains is an array"):
        Master(_pair(fmu3), step=0.1).run(stop_time=0.2, record=["A.gains"])


def test_fmi3_discard_and_terminate_keep_the_rows_before(fmu3):
    r = Master(_pair(fmu3, **{"B.t_fail": 0.3}), step=0.1).run(stop_time=1.0)
    assert r.status == "failed" and r.failure["component"] == "B"
    assert r.failure["function"] == "fmi3DoStep" and r.failure["status"] == "Discard"
    assert "step rejected (t_fail)" in r.error  # B's own log line, routed to B
    assert len(r.data) == 4 and r.steps == 3
    r = Master(_pair(fmu3, **{"A.t_end_sim": 0.5}), step=0.1).run(stop_time=1.0)
    assert r.status == "failed" and r.failure["component"] == "A"
    assert r.failure["status"] == "terminateSimulation"
    assert "asked to terminate" in r.error and len(r.data) == 6


def test_mixed_int32_and_fmi2_integer_connections(fmu3, tmp_path_factory):
    from fmus.build_test_fmus import build_all

    stair = build_all(tmp_path_factory.getbasetemp() / "master_test_fmus")["Stair"]
    system = System(name="mix", components={"A": fmu3, "S": stair, "B": fmu3},
                    connections=[Connection("A", "count", "S", "inc"),
                                 Connection("S", "counter", "B", "i_in")],
                    parameters={"S.period": 0.1})
    m = Master(system, step=0.1)
    assert [m.units[n].fmi for n in ("A", "S", "B")] == [3, 2, 3]
    r = m.run(stop_time=1.0)
    assert r.ok, r.error
    d = r.data
    # S adds A's new count in the same period (A first), B echoes S's counter
    assert list(d["S.counter"]) == [sum(range(1, k + 1)) for k in range(11)]
    assert np.array_equal(d["B.echo_i"][1:], d["S.counter"][1:])
    assert d["S.counter"].dtype == np.int32 == d["B.echo_i"].dtype

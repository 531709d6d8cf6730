"""The master's C loop (cosim.engine.cloop) against its generated Python loop.

The same system run both ways (``Master(loop="c")``, ``Master(loop="python")``) must give the
same record (every column equal), the same steps, status, message and failure: the paper loop
through the native FMUs (FMI 2.0 Gauss-Seidel, Jacobi with a step multiple and decimation,
FMI 3.0 and mixed), an FMU failing mid-run (FMI 2.0 and 3.0), stop conditions, the progress
word. Systems the C loop does not take (a pythonfmu FMU, ``COSIM_LOOP=python``) run the Python
loop, and ``loop="c"`` refuses them by name.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np
import pytest
from _native_support import native_fmus

from cosim.engine.master import Master, MasterError
from cosim.study.paper_ssp import write_paper_ssp

pytestmark = pytest.mark.fmu
T = 0.2
INF = float("inf")


@pytest.fixture(scope="module")
def native() -> dict[int, Path]:
    d = native_fmus()
    return {2: d / "native", 3: d / "native-fmi3"}


def _ssp(tmp_path: Path, native: dict[int, Path], fmi=(2, 2, 2), name="p") -> Path:
    c, a, r = (native[v] / f"{n}.fmu" for v, n in zip(fmi, ("IT2AFSTC", "TwoLinkArm",
                                                           "Reference")))
    return write_paper_ssp(tmp_path / f"{name}.ssp", c, a, r, stop_time=T)


def _both(ssp: Path, master_kw=None, **run_kw):
    out = {}
    for loop in ("c", "python"):
        r = Master(ssp, step=1e-3, loop=loop, **(master_kw or {})).run(**run_kw)
        assert r.loop == loop
        out[loop] = r
    return out["c"], out["python"]


def _same(a, b) -> None:
    assert (a.status, a.steps, a.error, a.failure) == (b.status, b.steps, b.error, b.failure)
    assert a.data.dtype.names == b.data.dtype.names and len(a.data) == len(b.data)
    for k in a.data.dtype.names:
        assert np.array_equal(a.data[k], b.data[k]), k


@pytest.mark.parametrize("case", ["fmi2", "fmi2-jacobi-multiple", "fmi3", "mixed"])
def test_c_loop_equals_python_loop(native, tmp_path, case):
    fmi = {"fmi3": (3, 3, 3), "mixed": (3, 2, 3)}.get(case, (2, 2, 2))
    kw: dict = {}
    run_kw: dict = {"stop_time": T}
    if case == "fmi2-jacobi-multiple":
        kw = {"algorithm": "jacobi", "multiples": {"Reference": 2}}
        run_kw["decimate"] = 4
    c, py = _both(_ssp(tmp_path, native, fmi), kw, **run_kw)
    assert c.ok and c.steps == 200
    _same(c, py)
    assert len(c.data) == (51 if "decimate" in run_kw else 201)


@pytest.mark.parametrize("fmi", [2, 3])
def test_c_loop_failure_as_python_loop(native, tmp_path, fmi):
    ssp = _ssp(tmp_path, native, (fmi,) * 3)
    c, py = _both(ssp, stop_time=0.05, params={"Arm.substep": 1e-3, "Arm.q0[1]": 1e6})
    assert c.status == "failed" and c.failure["function"].startswith(f"fmi{fmi}")
    _same(c, py)


def test_c_loop_stop_conditions_as_python_loop(native, tmp_path):
    ssp = _ssp(tmp_path, native)
    stops = {"Arm.q[1]": INF, "Controller.e[1]": 1e-3}  # the second one holds first
    c, py = _both(ssp, stop_time=T, stop_if=stops)
    assert c.status == "stopped" and c.failure["variable"] == "Controller.e[1]"
    _same(c, py)
    c, py = _both(ssp, stop_time=T, stop_if={"Arm.q[1]": INF})  # never holds
    assert c.ok
    _same(c, py)


def test_c_loop_writes_the_progress_word(native, tmp_path):
    ssp = _ssp(tmp_path, native)
    words = {}
    for loop in ("c", "python"):
        prog = (ctypes.c_int64 * 2)()
        r = Master(ssp, step=1e-3, loop=loop).run(stop_time=T, progress=prog)
        assert r.ok and r.loop == loop
        words[loop] = list(prog)
    assert words["c"] == words["python"] == [199, 3]  # the last period, its last component


def test_python_loop_where_the_c_loop_does_not_apply(native, tmp_path, monkeypatch):
    from _fmu_support import built_fmus

    d = built_fmus()
    ssp = write_paper_ssp(tmp_path / "py.ssp", d / "IT2AFSTC.fmu", d / "TwoLinkArm.fmu",
                          d / "Reference.fmu", stop_time=T)
    assert Master(ssp, step=1e-3).run(stop_time=0.01).loop == "python"  # pythonfmu FMUs
    with pytest.raises(MasterError, match="loop 'c': the C loop does not apply"):
        Master(ssp, step=1e-3, loop="c").run(stop_time=0.01)
    native_ssp = _ssp(tmp_path, native)
    assert Master(native_ssp, step=1e-3).run(stop_time=0.01).loop == "c"
    monkeypatch.setenv("COSIM_LOOP", "python")
    assert Master(native_ssp, step=1e-3).run(stop_time=0.01).loop == "python"
    with pytest.raises(MasterError, match="loop 'fast': use 'auto', 'c' or 'python'"):
        Master(native_ssp, step=1e-3, loop="fast")

"""Issue 19: FMU state save/restore in the master. ``Master.save_state()`` takes every
component's FMU state (fmi2GetFMUstate / fmi3GetFMUState through fmpy) and the master's own
(time, recorded rows, bus); ``restore_state`` returns the run to it, so run to t1, save, run
to t2, restore, run to t2 again gives identical results, equal to one ``Master.run``. An FMU
that does not declare canGetAndSetFMUstate is named in a clear error."""

from __future__ import annotations

import re
import zipfile
from pathlib import Path

import numpy as np
import pytest
from _fmu_support import built_fmus
from _native_support import native_fmus

from cosim.engine.master import Master, MasterError
from cosim.study.paper_ssp import write_paper_ssp

pytestmark = pytest.mark.fmu
T1, T2 = 0.1, 0.2
NAMES = ("IT2AFSTC", "TwoLinkArm", "Reference")


def _folder(kind: str) -> Path:
    if kind == "pythonfmu":
        return built_fmus()
    return native_fmus() / ("native" if kind == "native-fmi2" else "native-fmi3")


def _ssp(tmp_path: Path, fmus: list[Path], name: str = "loop.ssp") -> Path:
    return write_paper_ssp(tmp_path / name, *fmus, stop_time=T2)


def _equal(a: np.ndarray, b: np.ndarray) -> None:
    assert a.dtype.names == b.dtype.names and len(a) == len(b), (len(a), len(b))
    for k in a.dtype.names:
        assert np.array_equal(a[k], b[k]), k


@pytest.mark.parametrize("kind,algorithm", [("native-fmi2", "gauss-seidel"),
                                            ("native-fmi2", "jacobi"),
                                            ("native-fmi3", "gauss-seidel"),
                                            ("pythonfmu", "gauss-seidel")])
def test_run_save_run_restore_run_gives_identical_results(kind, algorithm, tmp_path):
    d = _folder(kind)
    m = Master(_ssp(tmp_path, [d / f"{n}.fmu" for n in NAMES]), step=1e-3, algorithm=algorithm)
    whole = m.run(stop_time=T2)
    assert whole.ok, whole.error
    m.start(stop_time=T2)
    assert m.advance(T1).ok and m.time == pytest.approx(T1)
    saved = m.save_state()
    assert (saved.time, saved.steps) == (pytest.approx(T1), 100)
    first = m.advance(T2)
    assert first.ok and first.steps == 200 and len(first.data) == 201
    m.restore_state(saved)
    assert m.time == pytest.approx(T1)
    back = m.result()
    assert back.steps == 100 and len(back.data) == 101  # rows back to t1 too
    _equal(back.data, first.data[:101])
    again = m.advance(T2)
    final = m.finish()
    _equal(first.data, again.data)  # the FMUs' states and the bus were restored
    _equal(whole.data, final.data)  # step by step = one run
    assert not np.array_equal(first.data["Arm.q[1]"][101:], first.data["Arm.q[1]"][100])


def _without_states(fmu: Path, dest: Path) -> Path:
    """A copy of ``fmu`` whose model description says canGetAndSetFMUstate="false"."""
    out = dest / fmu.name
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(out, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = re.sub(rb'canGetAndSetFMUstate="true"', b'canGetAndSetFMUstate="false"',
                              data)
            dst.writestr(item, data)
    return out


def test_a_component_that_cannot_save_its_state_is_named(tmp_path):
    d = _folder("native-fmi2")
    ref = _without_states(d / "Reference.fmu", tmp_path)
    m = Master(_ssp(tmp_path, [d / "IT2AFSTC.fmu", d / "TwoLinkArm.fmu", ref]), step=1e-3)
    with pytest.raises(MasterError, match="save_state: no run in progress"):
        m.save_state()
    m.start(stop_time=T2)
    m.advance(T1)
    with pytest.raises(MasterError, match=r"component Reference: Reference.fmu cannot save its "
                                          r"state .*canGetAndSetFMUstate"):
        m.save_state()
    assert m.advance(T2).ok  # the run goes on
    m.finish()


def test_a_state_of_another_run_and_bad_times_are_refused(tmp_path):
    d = _folder("native-fmi2")
    m = Master(_ssp(tmp_path, [d / f"{n}.fmu" for n in NAMES]), step=1e-3)
    m.start(stop_time=T2)
    m.advance(T1)
    saved = m.save_state()
    with pytest.raises(MasterError, match="a run is already in progress"):
        m.start(stop_time=T2)
    with pytest.raises(MasterError, match="a run is already in progress"):
        m.run(stop_time=T2)
    with pytest.raises(MasterError, match="must lie between the time reached"):
        m.advance(0.05)
    m.finish()
    m.start(stop_time=T2)
    with pytest.raises(MasterError, match="not a state saved by this run"):
        m.restore_state(saved)
    with pytest.raises(MasterError, match="advance: "):
        m.advance(0.3)
    m.close()
    with pytest.raises(MasterError, match="result: no run in progress"):
        m.result()

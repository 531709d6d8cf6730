"""Child process of ``tests/test_native_mirror.py``: controller FMUs of both kinds under fmpy.

``agree PYTHONFMU NATIVE2 NATIVE3``: every FMU (the pythonfmu IT2AFSTC and the native FMI 2.0
and 3.0 ones) runs the same open-loop inputs with non-zero universe centres at a
communication step of twice sample_period; u, s and the gains of the native FMUs equal the
pythonfmu FMU's within 1e-12 relative per step, and each FMU logs the sample_period warning
exactly once, with status warning, category logStatusWarning and the same text (the pythonfmu
message has the prefix ``IT2AFSTC instance '<name>': ``).

``reference PYTHONFMU NATIVE...``: fmpy's simulate_fmu of the reference FMU of a TOML
controller, pythonfmu and native, over 2 s at 1 ms: every output equal at every point.

``snap FMU...``: the Reference FMU (either kind) stepped at times 5e-4 h off the grid
publishes x_d at the grid point t0 + (k + 1) h (snapped: within 1e-3 h), at 2e-3 h off it
publishes x_d(t + h) as given (not snapped).

Each case prints ``ok`` at the end.
"""

from __future__ import annotations

import math
import random
import shutil
import sys

from fmpy import extract, read_model_description

CENTRES = {"q_centre[1]": 0.4, "q_centre[2]": -0.3, "dq_centre[1]": 0.25,
           "dq_centre[2]": -0.5, "s_centre[1]": 0.2, "s_centre[2]": -0.15}
INPUTS = ["q[1]", "q[2]", "dq[1]", "dq[2]", "q_ref[1]", "q_ref[2]", "dq_ref[1]", "dq_ref[2]",
          "ddq_ref[1]", "ddq_ref[2]"]
OUTPUTS = ["u[1]", "u[2]", "s[1]", "s[2]", "gain_a[1]", "gain_a[2]", "gain_b[1]", "gain_b[2]"]
H = 2e-3  # sample_period is 1e-3
STEPS = 150
TOL = 1e-12


def run(path: str, name: str) -> tuple[list[list[float]], list[tuple[int, str, str]]]:
    """The outputs after every step and the log messages (status, category, text)."""
    md = read_model_description(path)
    version = int(md.fmiVersion[0])
    unzip = extract(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    log: list[tuple[int, str, str]] = []
    ident = md.coSimulation.modelIdentifier
    if version == 2:
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            FMU2Slave,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        def logger(env, inst, status, category, message):
            log.append((status, category.decode(), message.decode()))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        s = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=ident,
                      instanceName=name)
        s.instantiate(callbacks=cb, loggingOn=True)
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.setReal([vr[n] for n in CENTRES], list(CENTRES.values()))
        set_real, get_real = s.setReal, s.getReal
    else:
        from fmpy.fmi3 import FMU3Slave

        def log3(env, status, category, message):
            log.append((status, category.decode(), message.decode()))

        s = FMU3Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=ident,
                      instanceName=name)
        s.instantiate(loggingOn=True, logMessage=log3)
        s.enterInitializationMode(startTime=0.0)
        s.setFloat64([vr[n] for n in CENTRES], list(CENTRES.values()))
        set_real, get_real = s.setFloat64, s.getFloat64
    s.exitInitializationMode()
    rng = random.Random(9)
    rows = []
    for k in range(STEPS):
        t = k * H
        x = [0.9 + rng.gauss(0, 0.4), 0.2 + rng.gauss(0, 0.4), rng.gauss(0, 0.4),
             rng.gauss(0, 0.4)]
        r = [math.sin(t), math.cos(t), math.cos(t), -math.sin(t), -math.sin(t), -math.cos(t)]
        set_real([vr[n] for n in INPUTS], x + r)
        s.doStep(currentCommunicationPoint=t, communicationStepSize=H)
        rows.append(list(get_real([vr[n] for n in OUTPUTS])))
    s.terminate()
    s.freeInstance()
    shutil.rmtree(unzip, ignore_errors=True)
    return rows, log


def case_agree(python_fmu: str, *native: str) -> None:
    ref_rows, ref_log = run(python_fmu, "py")
    warn = [m for m in ref_log if "differs from sample_period" in m[2]]
    assert len(warn) == 1, ref_log
    assert warn[0][:2] == (1, "logStatusWarning"), warn
    prefix = "IT2AFSTC instance 'py': "
    assert warn[0][2].startswith(prefix), warn
    text = warn[0][2][len(prefix):]
    assert text.startswith("the communication step 0.002 s differs from sample_period = "
                           "0.001 s"), text
    worst = 0.0
    for path in native:
        rows, log = run(path, "nat")
        w = [m for m in log if "differs from sample_period" in m[2]]
        assert w == [(1, "logStatusWarning", text)], (path, log)
        for k, (a, b) in enumerate(zip(rows, ref_rows)):
            for x, y in zip(a, b):
                d = abs(x - y) / max(abs(y), 1e-300)
                assert d <= TOL, (path, k, a, b)
                worst = max(worst, d)
    moved = max(abs(v) for v in ref_rows[-1][:2])
    assert moved > 0.0
    print(f"max relative difference {worst:.3g} over {STEPS} steps")
    print("ok")


def case_reference(python_fmu: str, *native: str) -> None:
    from fmpy import simulate_fmu

    def sim(path: str):
        return simulate_fmu(path, stop_time=2.0, output_interval=1e-3)

    ref = sim(python_fmu)
    outs = [n for n in ref.dtype.names if n != "time"]
    assert len(outs) >= 3 and len(ref) == 2001, (outs, len(ref))
    for path in native:
        got = sim(path)
        assert list(got.dtype.names) == list(ref.dtype.names), path
        for n in ref.dtype.names:
            assert (got[n] == ref[n]).all(), (path, n)
    print(f"{len(outs)} outputs equal at {len(ref)} points")
    print("ok")


def case_snap(*fmus: str) -> None:
    sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parent))
    from _native_glue_cases import Unit

    from fmu_plant.reference import SinusoidReference

    ref = SinusoidReference()
    names = [f"{b}[{i}]" for b in ("q_ref", "dq_ref", "ddq_ref") for i in (1, 2)]
    h = 1e-3
    for path in fmus:
        for off, snapped in ((5e-4, True), (-5e-4, True), (2e-3, False)):
            u = Unit(path, "snap")
            u.init()
            u.step(0.0, h)  # the first step fixes h0
            for k in range(1, 40):
                t = k * h + off * h
                u.step(t, h)
                want = ref.values((k + 1) * h if snapped else t + h)
                assert u.get_real(names) == want, (path, off, k)
            u.close()
    print("ok")


if __name__ == "__main__":
    globals()[f"case_{sys.argv[1]}"](*sys.argv[2:])

"""Glue-behaviour cases of the native FMUs, each run in its own process by
``tests/test_native_build.py`` (a crash of an FMU cannot take pytest down).

``python tests/_native_glue_cases.py CASE FMU`` runs the case against the FMU (FMI 2.0 or 3.0,
read from its model description) and exits 0; a failed check raises AssertionError (exit 1).
The numpy oracles (``ArmSimulator``, ``SinusoidReference``) are imported from the repository.
"""

from __future__ import annotations

import math
import random
import sys
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fmu_plant.arm import ArmParams, ArmSimulator  # noqa: E402
from fmu_plant.reference import SinusoidReference  # noqa: E402

ARM_X = ("q[1]", "q[2]", "dq[1]", "dq[2]")


class Unit:
    """One FMU instance behind a version-neutral interface (fmpy FMU2Slave / FMU3Slave)."""

    def __init__(self, fmu: str, name: str = "inst", unzip: str | None = None) -> None:
        self.fmu = fmu
        self.md = read_model_description(fmu)
        self.version = int(self.md.fmiVersion[0])
        self.dir = unzip or extract(fmu)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.messages: list[tuple[int, str]] = []
        ident = self.md.coSimulation.modelIdentifier
        if self.version == 2:
            from fmpy import calloc, free
            from fmpy.fmi2 import (
                FMU2Slave,
                fmi2CallbackAllocateMemoryTYPE,
                fmi2CallbackFreeMemoryTYPE,
                fmi2CallbackFunctions,
                fmi2CallbackLoggerTYPE,
            )

            def logger(env, inst, status, category, message):
                self.messages.append((status, message.decode()))

            cb = fmi2CallbackFunctions()
            cb.logger = fmi2CallbackLoggerTYPE(logger)
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            self._cb = cb
            self.s = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                               modelIdentifier=ident, instanceName=name)
            self.s.instantiate(callbacks=cb, loggingOn=True)
        else:
            from fmpy.fmi3 import FMU3Slave

            def log3(env, status, category, message):
                self.messages.append((status, message.decode()))

            self.s = FMU3Slave(guid=self.md.guid, unzipDirectory=self.dir,
                               modelIdentifier=ident, instanceName=name)
            self.s.instantiate(loggingOn=True, logMessage=log3)

    def init(self, t0: float = 0.0, **params: float) -> None:
        if self.version == 2:
            self.s.setupExperiment(startTime=t0)
            self.set(**params)
            self.s.enterInitializationMode()
        else:
            self.s.enterInitializationMode(startTime=t0)
            self.set(**params)
        self.s.exitInitializationMode()

    def set(self, **values: float) -> None:
        for name, v in values.items():
            if self.types[name] in ("Integer", "Int32"):
                (self.s.setInteger if self.version == 2 else self.s.setInt32)(
                    [self.vr[name]], [int(v)])
            else:
                self.set_real([name], [v])

    def set_real(self, names, values):
        vrs = [self.vr[n] if isinstance(n, str) else n for n in names]
        return (self.s.setReal if self.version == 2 else self.s.setFloat64)(vrs, values)

    def get_real(self, names):
        vrs = [self.vr[n] if isinstance(n, str) else n for n in names]
        return list((self.s.getReal if self.version == 2 else self.s.getFloat64)(vrs))

    def get_boolean(self, names):
        return list(self.s.getBoolean([self.vr[n] if isinstance(n, str) else n for n in names]))

    def step(self, t: float, h: float):
        return self.s.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def get_state(self):
        return self.s.getFMUstate() if self.version == 2 else self.s.getFMUState()

    def set_state(self, st):
        return self.s.setFMUstate(st) if self.version == 2 else self.s.setFMUState(st)

    def serialize(self, st) -> bytes:
        f = self.s.serializeFMUstate if self.version == 2 else self.s.serializeFMUState
        return bytes(f(st))

    def deserialize(self, data: bytes):
        f = self.s.deSerializeFMUstate if self.version == 2 else self.s.deserializeFMUState
        return f(data)

    def free_state(self, st):
        return self.s.freeFMUstate(st) if self.version == 2 else self.s.freeFMUState(st)

    def reset(self):
        self.s.reset()

    def close(self):
        try:
            self.s.terminate()
        except FMICallException:
            pass
        self.s.freeInstance()


def fails(fn, *args, status: int = 3, **kwargs) -> None:
    """``fn`` raises FMICallException with ``status`` (3: error, 2: discard)."""
    try:
        fn(*args, **kwargs)
    except FMICallException as exc:
        assert exc.status == status, f"{fn}: status {exc.status}, expected {status}"
        return
    raise AssertionError(f"{fn} did not fail")


def is_arm(u: Unit) -> bool:
    return "u[1]" in u.vr and "q0[1]" in u.vr


#: A Sensor with noise and a delay line, for the forged states.
SENSOR_FORGE_PARAMS = {"noise_q[1]": 1e-3, "noise_dq[2]": 1e-2, "delay": 3, "seed": 5}


def is_sensor(u: Unit) -> bool:
    return "noise_q[1]" in u.vr


def _real(v) -> bool:
    return v.type in ("Real", "Float64") and v.name != "time"


def real_inputs(u: Unit) -> list[str]:
    return [v.name for v in u.md.modelVariables if _real(v) and v.causality == "input"]


def first_parameter(u: Unit) -> str:
    return next(v.name for v in u.md.modelVariables
                if _real(v) and v.causality == "parameter" and v.variability == "fixed")


def outputs(u: Unit) -> list[float]:
    return u.get_real([v.name for v in u.md.modelVariables
                       if _real(v) and v.causality == "output"])


def drive(u: Unit, k0: int, n: int, h: float = 1e-3, seed: int = 1) -> list[list[float]]:
    """n steps from k h (grid times) with random inputs; the outputs after each step."""
    rng = random.Random(seed + k0)
    names = real_inputs(u)
    scale = 5.0 if is_arm(u) else 1.0
    out = []
    for k in range(k0, k0 + n):
        if names:
            u.set_real(names, [rng.uniform(-scale, scale) for _ in names])
        u.step(k * h, h)
        out.append(outputs(u))
    return out


# ----------------------------------------------------------------------------- cases

def case_equivalence(fmu: str) -> None:
    """Per step equal to the numpy ArmSimulator / SinusoidReference (1e-12 relative)."""
    if "q0[1]" in {v.name for v in read_model_description(fmu).modelVariables}:
        nominal = {"mass_variation": False, "disturbance": False}  # the FMU's defaults
        settings = [(dict(nominal), {}), ({"integrator": "rk4", "substep": 1e-4},
                                          {"integrator": "rk4", "substep": 1e-4,
                                           "mass_variation": True, "disturbance": True}),
                    ({"coriolis": "paper", "mass_variation": False},
                     {"coriolis_paper": True, "mass_variation": False, "disturbance": True})]
        u = Unit(fmu)
        assert u.get_real(list(ARM_X)) == [1.2, 0.4, 0.0, 0.0]  # x0, before initialization
        u.set(**{"q0[2]": -0.3})
        assert u.get_real(list(ARM_X)) == [1.2, -0.3, 0.0, 0.0]
        u.close()
        for py, fm in settings:
            u = Unit(fmu)
            strings = {k: v for k, v in fm.items() if isinstance(v, str)}
            bools = {k: v for k, v in fm.items() if isinstance(v, bool)}
            reals = {k: v for k, v in fm.items() if k not in strings and k not in bools}
            if u.version == 2:
                u.s.setupExperiment(startTime=0.0)
            else:
                u.s.enterInitializationMode(startTime=0.0)
            for k, v in strings.items():
                u.s.setString([u.vr[k]], [v])
            for k, v in bools.items():
                u.s.setBoolean([u.vr[k]], [v])
            u.set(**reals)
            if u.version == 2:
                u.s.enterInitializationMode()
            u.s.exitInitializationMode()
            integ = py.pop("integrator", "dp5")
            sub = py.pop("substep", None)
            sim = ArmSimulator(ArmParams(**py), integrator=integ, substep=sub)
            rng = np.random.default_rng(7)
            h = 1e-3
            for k in range(1500):
                torque = rng.normal(size=2) * 4.0
                u.set_real(["u[1]", "u[2]"], list(torque))
                u.step(k * h, h)
                want = np.array(sim.advance_values(k * h, h, torque))
                got = np.array(u.get_real(list(ARM_X)))
                assert np.all(np.abs(got - want) <= 1e-12 * np.maximum(1.0, np.abs(want))), \
                    (k, py, got, want)
            u.close()
    else:
        u = Unit(fmu)
        names = [f"{b}[{i}]" for b in ("q_ref", "dq_ref", "ddq_ref") for i in (1, 2)]
        # published at instantiation already, as the pythonfmu slave does
        assert u.get_real(names) == SinusoidReference().values(0.0)
        params = {"amplitude[1]": 0.7, "omega[2]": 2.5, "phase[1]": 0.3, "offset[2]": -0.2}
        ref = SinusoidReference(amplitude=(0.7, 1.0), omega=(1.0, 2.5), phase=(0.3, math.pi / 2),
                                offset=(0.0, -0.2))
        if u.version == 2:
            u.s.setupExperiment(startTime=0.0)
            u.s.enterInitializationMode()
        else:
            u.s.enterInitializationMode(startTime=0.0)
        u.set(**params)
        assert u.get_real(names) == ref.values(0.0)  # recomputed in initialization mode
        u.s.exitInitializationMode()
        assert u.get_real(names) == ref.values(0.0)
        h = 1e-3
        for k in range(3000):
            u.step(k * h, h)
            want = ref.values((k + 1) * h)
            got = u.get_real(names)
            assert all(abs(g - w) <= 1e-12 * max(1.0, abs(w)) for g, w in zip(got, want)), k
        u.close()


def case_bad_vr(fmu: str) -> None:
    """A value reference of another type or unknown: fmi2Error, logged; the instance steps on
    exactly as a healthy one."""
    a, b = Unit(fmu, "a"), Unit(fmu, "b")
    a.init()
    b.init()
    bool_vr = next((v.valueReference for v in a.md.modelVariables if v.type == "Boolean"), None)
    real_vr = next(v.valueReference for v in a.md.modelVariables if v.type in ("Real", "Float64")
                   and v.name != "time")
    if bool_vr is not None:
        fails(a.get_real, [bool_vr])
        fails(a.set_real, [bool_vr], [1.0])
        assert any("is a Boolean variable" in m for _, m in a.messages), a.messages
    fails(a.get_boolean, [real_vr])
    fails(a.get_real, [99999])
    assert any("99999" in m for _, m in a.messages), a.messages
    # setters of outputs are refused
    out = next(v for v in a.md.modelVariables if v.causality == "output")
    fails(a.set_real, [out.valueReference], [1.0])
    assert any(out.name in m and "output" in m for _, m in a.messages)
    assert drive(a, 0, 50) == drive(b, 0, 50)
    a.close()
    b.close()


def case_logging(fmu: str) -> None:
    """Log categories as the pythonfmu FMUs declare them: an unknown one is refused; with only
    logStatusError enabled a warning is not sent, an error is."""
    u = Unit(fmu)
    fails(u.s.setDebugLogging, True, ["logNonsense"])
    assert any("logNonsense" in m for _, m in u.messages)
    u.init()
    u.s.setDebugLogging(True, ["logStatusError"])
    n = len(u.messages)
    if "sample_period" in u.vr:  # a controller: a step off its period warns, not sent here
        u.step(0.0, 2e-3)
        assert len(u.messages) == n, u.messages[n:]
    name = first_parameter(u)
    fails(u.set_real, [name], [1.5])  # a fixed parameter after initialization: an error
    assert len(u.messages) == n + 1 and u.messages[-1][0] == 3, u.messages[n:]
    fails(u.get_real, [99999])
    assert len(u.messages) == n + 2 and u.messages[-1][0] == 3
    u.s.setDebugLogging(False, [])
    fails(u.get_real, [99998])  # errors reach the host even with logging off
    assert u.messages[-1][0] == 3 and "99998" in u.messages[-1][1]
    u.close()


def case_null_pointers(fmu: str) -> None:
    """NULL instances, NULL value-reference / value arrays, a NULL category list: fmi2Error,
    never a crash; the instance steps on."""
    from ctypes import c_double, c_uint32

    u, ref = Unit(fmu, "a"), Unit(fmu, "b")
    u.init()
    ref.init()
    s, c = u.s, u.s.component
    v = u.version
    buf = (c_double * 2)()
    get = s.fmi2GetReal if v == 2 else s.fmi3GetFloat64
    set_ = s.fmi2SetReal if v == 2 else s.fmi3SetFloat64
    extra = () if v == 2 else (2,)
    fails(get, c, None, 2, buf, *extra)
    fails(set_, c, None, 2, buf, *extra)
    vrs = (c_uint32 * 2)(0, 1)
    fails(get, c, vrs, 2, None, *extra)
    fails(set_, c, vrs, 2, None, *extra)
    if v == 2:
        fails(s.fmi2DoStep, None, 0.0, 1e-3, 1)
        fails(s.fmi2SetDebugLogging, c, 1, 3, None)
        fails(s.fmi2GetFMUstate, c, None)
    else:
        fails(s.fmi3DoStep, None, 0.0, 1e-3, False, None, None, None, None)
        fails(s.fmi3SetDebugLogging, c, True, 3, None)
        fails(s.fmi3GetFMUState, c, None)
    assert drive(u, 0, 20) == drive(ref, 0, 20)
    u.close()
    ref.close()


def case_fixed_parameter(fmu: str) -> None:
    """A fixed parameter set after initialization is refused (fmi2Error, as the pythonfmu
    FMUs), nothing written, the instance still stepping."""
    u = Unit(fmu)
    u.init()
    name = first_parameter(u)
    before = u.get_real([name])
    fails(u.set_real, [name], [before[0] + 1.0])
    assert u.get_real([name]) == before
    assert any(s == 3 and name in m and "not allowed" in m for s, m in u.messages), u.messages
    drive(u, 0, 3)
    u.close()


def case_state(fmu: str) -> None:
    """get/set/serialize/deserialize: bit-identical replay; the outputs right after setFMUstate
    are those of the snapshot; a deserialized state restores in another instance too."""
    u = Unit(fmu, "a")
    u.init()
    drive(u, 0, 100)
    st = u.get_state()
    snap = outputs(u)
    first = drive(u, 100, 200)
    u.set_state(st)
    assert outputs(u) == snap
    assert drive(u, 100, 200) == first
    data = u.serialize(st)
    assert u.serialize(st) == data
    st2 = u.deserialize(data)
    u.set_state(st2)
    assert outputs(u) == snap
    assert drive(u, 100, 200) == first
    v = Unit(fmu, "b")
    v.init()
    drive(v, 0, 7)
    st3 = v.deserialize(data)
    v.set_state(st3)
    assert outputs(v) == snap
    assert drive(v, 100, 200) == first
    u.free_state(st)
    u.free_state(st2)
    v.free_state(st3)
    # a state of one instance is refused by another (never dereferenced as foreign)
    st4 = u.get_state()
    fails(v.set_state, st4)
    u.free_state(st4)
    u.close()
    v.close()


def case_deserialize_garbage(fmu: str) -> None:
    """Random bytes, a truncated or damaged state: fmi2Error; the instance is unchanged."""
    u, ref = Unit(fmu, "a"), Unit(fmu, "b")
    u.init()
    ref.init()
    drive(u, 0, 30)
    drive(ref, 0, 30)
    st = u.get_state()
    data = u.serialize(st)
    rng = random.Random(3)
    bad = [bytes(rng.getrandbits(8) for _ in range(len(data))), data[:-1], data + b"\0",
           b"", data[:40] + bytes([data[40] ^ 1]) + data[41:],
           data[:-3] + bytes([data[-3] ^ 0x80]) + data[-2:]]
    for blob in bad:
        fails(u.deserialize, blob)
    assert outputs(u) == outputs(ref)
    assert drive(u, 30, 50) == drive(ref, 30, 50)
    u.free_state(st)
    u.close()
    ref.close()


def case_foreign_state(fmu: str, other: str) -> None:
    """A serialized state of another FMU is refused."""
    o = Unit(other, "o")
    o.init()
    data = o.serialize(o.get_state())
    u = Unit(fmu, "u")
    u.init()
    fails(u.deserialize, data)
    assert any("serialized state of this FMU" in m or "another FMU" in m for _, m in u.messages)
    assert len(drive(u, 0, 5)) == 5
    o.close()
    u.close()


def case_reset(fmu: str) -> None:
    """fmi2Reset gives the freshly instantiated state (parameters back to their start)."""
    u, fresh = Unit(fmu, "a"), Unit(fmu, "b")
    name = first_parameter(u)
    params = {name: fresh.get_real([name])[0] * 0.5 + 0.25}
    u.init(**params)
    drive(u, 0, 40)
    u.reset()
    assert u.get_real(list(params)) == fresh.get_real(list(params))
    assert outputs(u) == outputs(fresh)
    u.init()
    fresh.init()
    assert drive(u, 0, 60) == drive(fresh, 0, 60)
    u.close()
    fresh.close()


def case_call_order(fmu: str) -> None:
    """Calls out of order answer fmi2Error with a message and break nothing."""
    u, ref = Unit(fmu, "a"), Unit(fmu, "b")
    fails(u.step, 0.0, 1e-3)  # before initialization
    assert any("not allowed" in m for _, m in u.messages)
    u.init()
    ref.init()
    fails(u.s.exitInitializationMode)  # twice
    if u.version == 2:
        fails(u.s.setupExperiment, startTime=0.0)
    fails(u.step, 0.0, 0.0)  # step size 0
    fails(u.step, 0.0, float("nan"))
    assert drive(u, 0, 20) == drive(ref, 0, 20)
    u.s.terminate()
    fails(u.step, 0.02, 1e-3)  # after terminate
    assert any("after Terminate" in m for _, m in u.messages)
    u.s.freeInstance()
    ref.close()


def case_time_snapping(fmu: str) -> None:
    """A float-accumulated host clock (t += h, as ecos) gives the same outputs as k h."""
    h = 1e-3
    n = 8500  # t += h leaves the 1e-9 h band of k h after 7981 steps
    t = 0.0
    drift = 0.0
    a, b = Unit(fmu, "a"), Unit(fmu, "b")
    params = {"g": 0.0} if is_arm(a) else {}  # no gravity: the open-loop arm stays finite
    a.init(**params)
    b.init(**params)
    rng = random.Random(5)
    for k in range(n):
        if is_arm(a):
            torque = [rng.uniform(-1, 1), rng.uniform(-1, 1)]
            a.set_real(["u[1]", "u[2]"], torque)
            b.set_real(["u[1]", "u[2]"], torque)
        a.step(t, h)
        b.step(k * h, h)
        t += h
        drift = max(drift, abs(t - (k + 1) * h))
        assert outputs(a) == outputs(b), k
    assert drift > 1e-9 * h, drift  # the accumulated clock does leave the 1e-9 h band
    a.close()
    b.close()


def case_off_grid(fmu: str) -> None:
    """A host that changes its step to a non-multiple of its first one: the times are used as
    given (no snapping off the grid); the reference publishes x_d(t + h)."""
    u = Unit(fmu)
    u.init()
    ref = SinusoidReference()
    names = [f"{b}[{i}]" for b in ("q_ref", "dq_ref", "ddq_ref") for i in (1, 2)]
    t = 0.0
    for h in (1e-3, 1e-3, 0.7e-3, 0.3e-3, 2e-3, 1.3e-3):
        u.step(t, h)
        assert u.get_real(names) == ref.values(t + h), (t, h)
        t += h
    u.close()


def case_nan_input(fmu: str) -> None:
    """A NaN input: fmi2Discard naming the variable and the value, latched."""
    u = Unit(fmu)
    u.init()
    drive(u, 0, 3)
    name = real_inputs(u)[0]
    u.set_real([name], [float("nan")])
    fails(u.step, 3e-3, 1e-3, status=2)
    assert any(s == 2 and name in m and "nan" in m for s, m in u.messages), u.messages
    u.set_real([name], [0.0])
    fails(u.step, 4e-3, 1e-3, status=2)
    assert any("failed earlier" in m for _, m in u.messages)
    if u.version == 2:
        from fmpy.fmi2 import fmi2Terminated

        assert u.s.getBooleanStatus(fmi2Terminated) == 1
    u.close()


def case_bad_parameter(fmu: str) -> None:
    """An out-of-range parameter: exitInitializationMode fails naming it; Reset recovers."""
    u = Unit(fmu)
    if u.version == 2:
        u.s.setupExperiment(startTime=0.0)
    else:
        u.s.enterInitializationMode(startTime=0.0)
    name, value, words = (("m1", -1.0, "m1 must be > 0") if is_arm(u)
                          else ("noise_q[1]", -1.0, "noise_std: expected 4 finite numbers >= 0")
                          if is_sensor(u)
                          else ("omega[1]", float("inf"), "omega[1] = inf is not finite"))
    u.set(**{name: value})
    if u.version == 2:
        u.s.enterInitializationMode()
    fails(u.s.exitInitializationMode)
    assert any(words in m for _, m in u.messages), u.messages
    fails(u.step, 0.0, 1e-3)
    u.reset()
    u.init()
    assert len(drive(u, 0, 5)) == 5
    u.close()


def case_instances(fmu: str) -> None:
    """Several instances in one process stay independent."""
    units = [Unit(fmu, f"i{j}") for j in range(3)]
    solo = [Unit(fmu, f"s{j}") for j in range(3)]
    key = first_parameter(units[0])
    base = units[0].get_real([key])[0]
    for j, (x, y) in enumerate(zip(units, solo)):
        x.init(**{key: base * (1.0 + 0.25 * j)})
        y.init(**{key: base * (1.0 + 0.25 * j)})
    together = [[], [], []]
    for k in range(30):
        for j, x in enumerate(units):
            together[j] += drive(x, k, 1, seed=j)
    for j, y in enumerate(solo):
        alone = []
        for k in range(30):
            alone += drive(y, k, 1, seed=j)
        assert alone == together[j]
    for x in units + solo:
        x.close()


def case_time_variable(fmu: str) -> None:
    """FMI 3.0: the independent variable time reads the last communication point; it cannot
    be set."""
    u = Unit(fmu)
    u.init()
    tvr = u.vr["time"]
    drive(u, 0, 10)
    assert abs(u.get_real([tvr])[0] - 0.01) < 1e-15
    fails(u.set_real, [tvr], [1.0])
    u.close()


# ----------------------------------------------------------------------------- health (issue 21)

def is_controller(u: Unit) -> bool:
    return "sigma_min_G" in u.vr


def healthy(u: Unit, what: str) -> None:
    """After an OK step: every Real output finite, and the FMU's own state (every learned
    quantity) accepted by a fresh instance through serialize/deserialize."""
    out = outputs(u)
    assert all(math.isfinite(x) for x in out), (what, out)
    st = u.get_state()
    data = u.serialize(st)
    u.free_state(st)
    if data[:1] == b"{":  # a pythonfmu FMU's state (JSON): every number in it finite
        import json

        bad = [x for x in _numbers(json.loads(data.decode())) if not math.isfinite(x)]
        assert not bad, (what, "non-finite numbers in the pythonfmu state", bad[:5])
        return
    # every double of the model block (learned parameters, rates, integrals, gains, the arm
    # state; the scratch of a committed step holds committed values) is finite
    import struct

    m = _model_offset(data)
    block = struct.unpack_from(f"<{(len(data) - m) // 8}d", data, m)
    bad = [(8 * i, x) for i, x in enumerate(block) if not math.isfinite(x)]
    assert not bad, (what, "non-finite doubles in the model state at byte offsets", bad[:5])
    other = Unit(u.fmu, "health_check", unzip=u.dir)
    st2 = other.deserialize(data)  # raises when the state holds a non-finite learned value
    other.set_state(st2)
    assert outputs(other) == out, what
    other.free_state(st2)
    other.close()


def _numbers(x):
    """Every float and int in a decoded JSON state."""
    if isinstance(x, bool):
        return
    if isinstance(x, int | float):
        yield float(x)
    elif isinstance(x, dict):
        for y in x.values():
            yield from _numbers(y)
    elif isinstance(x, list):
        for y in x:
            yield from _numbers(y)


def step_or_refuse(u: Unit, t: float, h: float, what: str) -> bool:
    """One step: OK and healthy, or Discard (2) / Error (3) with a message; True when OK."""
    n = len(u.messages)
    try:
        u.step(t, h)
    except FMICallException as exc:
        assert exc.status in (2, 3), (what, exc.status)
        assert any(s >= 2 for s, _ in u.messages[n:]), (what, u.messages[n:])
        return False
    healthy(u, what)
    return True


def _controller_inputs(u: Unit, k: int) -> dict[str, float]:
    names = real_inputs(u)
    return {n: 0.1 * math.sin(0.37 * (k + 1) * (i + 1)) for i, n in enumerate(names)}


def case_huge_input(fmu: str, name: str, value: str) -> None:
    """A finite but huge input (dq[2] = 1e300, dq_ref[1] = 1e155): the step that meets it and
    every later one is OK and healthy, or refused naming the input and its value."""
    u = Unit(fmu)
    u.init()
    h = 1e-3
    for k in range(5):
        u.set(**_controller_inputs(u, k))
        assert step_or_refuse(u, k * h, h, "warm-up")
    x = float(value)
    u.set(**{name: x})
    refused = not step_or_refuse(u, 5 * h, h, f"{name} = {value}")
    for k in range(6, 12):
        if refused:
            break
        refused = not step_or_refuse(u, k * h, h, f"after {name} = {value}")
    if refused:
        text = " ".join(m for s, m in u.messages if s >= 2)
        assert name in text and repr(x) in text, text
    u.close()


def case_time_jump(fmu: str, kind: str) -> None:
    """A huge time jump: a step of h = 1e300 (then the next step), or a first step at
    t = -1e300 (then steps from 0): every OK step healthy, a refused one named."""
    u = Unit(fmu)
    u.init()
    h = 1e-3
    times = ([(0.0, h), (h, h), (2 * h, 1e300), (2 * h + 1e300, h), (3 * h + 1e300, h)]
             if kind == "h" else [(-1e300, h), (0.0, h), (h, h), (2 * h, h)])
    for k, (t, hh) in enumerate(times):
        u.set(**_controller_inputs(u, k))
        if not step_or_refuse(u, t, hh, f"{kind}: step {k} at t = {t!r}, h = {hh!r}"):
            break
    u.close()


def case_time_overflow(fmu: str) -> None:
    """doStep(DBL_MAX, DBL_MAX): t + h overflows: fmi2Error naming it; lastSuccessfulTime
    stays finite and the FMU still accepts its own state."""
    import sys as _sys

    u = Unit(fmu)
    u.init()
    drive(u, 0, 3)
    big = _sys.float_info.max
    fails(u.step, big, big)
    assert any("not finite" in m and "communicationStepSize" in m for _, m in u.messages), \
        u.messages[-3:]
    if u.version == 2:
        from fmpy.fmi2 import fmi2LastSuccessfulTime

        assert math.isfinite(u.s.getRealStatus(fmi2LastSuccessfulTime))
    healthy(u, "after doStep(DBL_MAX, DBL_MAX)")
    u.close()


def case_arm_bounded(fmu: str) -> None:
    """TwoLinkArm: substep outside its declared range [1e-7, 1] is refused at initialization
    (5, 1e-8); a step that needs more than 1e5 internal steps (doStep(0.021, 1e4), or 1 s at
    substep 1e-7) is refused before it starts (fmi2Discard, naming h, substep and the limit)."""
    for sub in (5.0, 1e-8, 0.0):
        u = Unit(fmu)
        if u.version == 2:
            u.s.setupExperiment(startTime=0.0)
        else:
            u.s.enterInitializationMode(startTime=0.0)
        u.set(substep=sub)
        if u.version == 2:
            u.s.enterInitializationMode()
        fails(u.s.exitInitializationMode)
        assert any("substep" in m and "[1e-07, 1]" in m for _, m in u.messages), u.messages
        u.close()
    for sub, t, h in ((1e-3, 0.021, 1e4), (1e-7, 0.0, 1.0)):
        u = Unit(fmu)
        u.init(substep=sub)
        fails(u.step, t, h, status=2)
        assert any("100000" in m and "substep" in m for _, m in u.messages), u.messages
        assert u.get_real(list(ARM_X)) == [1.2, 0.4, 0.0, 0.0]  # nothing was integrated
        u.close()
    u = Unit(fmu)
    u.init(substep=1e-3)
    u.step(0.0, 10.0)  # 1e4 internal steps: within the limit, allowed
    u.close()


def _fnv1a(data: bytes) -> int:
    h = 14695981039346656037
    for b in data:
        h = ((h ^ b) * 1099511628211) & 0xFFFFFFFFFFFFFFFF
    return h


def forge(data: bytes, offset: int, value: bytes) -> bytes:
    """The serialized state with `value` written at `offset` (from the start of the blob) and
    a recomputed checksum (FNV-1a is public: the checksum is against corruption only)."""
    import struct

    b = bytearray(data)
    b[offset:offset + len(value)] = value
    b[32:40] = struct.pack("<Q", _fnv1a(bytes(b[48:])))
    return bytes(b)


def forge_every_slot(data: bytes, start: int, value: bytes,
                     stop: int | None = None) -> list[tuple[int, bytes]]:
    """(offset, forged blob) for every ``len(value)``-byte slot from ``start`` to ``stop``
    (default: the end), each with its checksum recomputed: one FNV-1a pass over the blob for
    all slots at once (numpy, one lane per slot; uint64 arithmetic wraps as FNV's does)."""
    import struct

    width = len(value)
    offsets = list(range(start, (len(data) if stop is None else stop) - width + 1, width))
    if not offsets:
        return []
    h = np.full(len(offsets), _fnv1a(data[48:start]), dtype=np.uint64)
    raw, val = np.frombuffer(data, dtype=np.uint8), np.frombuffer(value, dtype=np.uint8)
    prime, lanes = np.uint64(1099511628211), np.arange(len(offsets))
    for pos in range(start, len(data)):
        byte = np.full(len(offsets), raw[pos], dtype=np.uint64)
        slot = (pos - start) // width
        if slot < len(offsets):
            byte[lanes == slot] = val[(pos - start) % width]
        h = (h ^ byte) * prime
    blobs = []
    for j, off in enumerate(offsets):
        b = bytearray(data)
        b[off:off + width] = value
        b[32:40] = struct.pack("<Q", int(h[j]))
        blobs.append((off, bytes(b)))
    return blobs


GLUE_SIZE = 552  # sizeof(FmuGlueState): 4 ints, 3 doubles, 512 chars


def _real_offset(u: Unit, name: str) -> int:
    """Offset of a Real variable's value in a serialized state (values.real[index])."""
    import re

    text = (Path(u.dir) / "sources" / "model_variables.h").read_text()
    macro = "R_" + re.sub(r"[^A-Za-z0-9]", "_", name).strip("_")
    m = re.search(rf"#define {re.escape(macro)}\s+(\d+)", text)
    if m is None:  # mangled differently: look the variable up in the table
        raise KeyError(name)
    return 48 + GLUE_SIZE + 8 * int(m.group(1))


def _model_offset(data: bytes) -> int:
    """Offset of the model block in a serialized state (its size is in the header at 40)."""
    import struct

    return len(data) - struct.unpack("<Q", data[40:48])[0]


def case_forged_states(fmu: str) -> None:
    """Forged states (a valid checksum over forged values) are refused: a NaN/inf output, an
    out-of-range parameter, NaN in a Boolean; for TwoLinkArm substep 1e-10 and a NaN arm
    state; for a controller lambda = -1 and 1e300; and every 8-byte slot of the model block
    set to NaN is refused or harmless (the instance stays healthy)."""
    import struct

    u = Unit(fmu, "a")
    u.init(**(SENSOR_FORGE_PARAMS if is_sensor(u) else {}))
    drive(u, 0, 20)
    st = u.get_state()
    data = u.serialize(st)
    model = _model_offset(data)
    slots = [(model, None)]
    nan, inf = struct.pack("<d", float("nan")), struct.pack("<d", float("inf"))
    forged = []
    outs = [v.name for v in u.md.modelVariables if _real(v) and v.causality == "output"]
    forged += [(f"output {outs[0]} = nan", forge(data, _real_offset(u, outs[0]), nan)),
               (f"output {outs[-1]} = inf", forge(data, _real_offset(u, outs[-1]), inf))]
    if is_arm(u):
        forged += [("substep = 1e-10", forge(data, model + 144, struct.pack("<d", 1e-10))),
                   ("parameter substep = 1e-10",
                    forge(data, _real_offset(u, "substep"), struct.pack("<d", 1e-10))),
                   ("arm state q[1] = nan", forge(data, model + 152, nan)),
                   ("parameter m1 = -1", forge(data, _real_offset(u, "m1"),
                                               struct.pack("<d", -1.0)))]
    elif is_controller(u):
        forged += [("lambda[1] (built) = -1", forge(data, model, struct.pack("<d", -1.0))),
                   ("lambda[1] (built) = 1e300", forge(data, model, struct.pack("<d", 1e300))),
                   ("parameter lambda[1] = nan",
                    forge(data, _real_offset(u, "lambda[1]"), nan))]
    elif is_sensor(u):
        # sensor_model.c SensorData: settings (noise_std, quantum, delay, seed) at 0, the four
        # generators (state_hi, state_lo, inc_hi, inc_lo) at 80, samples 208, head 216, the
        # delay line (10000 x 4 doubles) at 224, the published measurement in the last 32
        line, end = model + 224, len(data) - 32
        forged += [("noise_std[1] (built) = -1", forge(data, model, struct.pack("<d", -1.0))),
                   ("parameter noise_q[1] = -1",
                    forge(data, _real_offset(u, "noise_q[1]"), struct.pack("<d", -1.0))),
                   ("generator increment of q[1]", forge(data, model + 96, b"\x01" * 8)),
                   ("delay-line head = delay", forge(data, model + 216, struct.pack("<q", 3))),
                   ("delay line q[1] = nan", forge(data, line, nan)),
                   ("unused delay line = 1", forge(data, line + 3 * 32,
                                                   struct.pack("<d", 1.0))),
                   ("measurement q[1] = 2", forge(data, end, struct.pack("<d", 2.0)))]
        # every slot before and in the used line (delay 3) and of the first unused entry, and
        # the measurement; the rest of the unused line is the same zero check
        slots = [(model, line + 4 * 32), (end, None)]
    else:
        forged += [("parameter amplitude[1] = inf",
                    forge(data, _real_offset(u, "amplitude[1]"), inf))]
    for what, blob in forged:
        n = len(u.messages)
        fails(u.deserialize, blob)
        assert any("refused" in m or "not finite" in m or "not a state" in m
                   for _, m in u.messages[n:]), (what, u.messages[n:])
    # every slot of the model block: refused, or accepted and harmless
    accepted = 0
    every = [b for start, stop in slots for b in forge_every_slot(data, start, nan, stop)]
    for off, blob in every:
        try:
            st2 = u.deserialize(blob)
        except FMICallException:
            continue
        accepted += 1
        u.set_state(st2)
        u.free_state(st2)
        healthy_or_refused(u, f"NaN at model offset {off - model}")
        u.set_state(st)
    u.free_state(st)
    u.close()


def healthy_or_refused(u: Unit, what: str) -> None:
    """Finite outputs, then three steps: each refused, or OK with finite outputs; after three
    OK steps every double of the instance's own state is finite (as the fuzz harness wants:
    a forged value the checks let through must not survive in the state)."""
    out = outputs(u)
    assert all(math.isfinite(x) for x in out), (what, out)
    for k in range(20, 23):  # the forged states were taken at t = 0.02
        u.set(**{n: 0.05 for n in real_inputs(u)})
        try:
            u.step(k * 1e-3, 1e-3)
        except FMICallException as exc:
            assert exc.status in (2, 3), what
            return
        assert all(math.isfinite(x) for x in outputs(u)), (what, k)
    state_doubles_finite(u, what)


def state_doubles_finite(u: Unit, what: str) -> None:
    """Every double of the model block of u's current state is finite (the block's integer
    words skipped: STATE_INTEGERS of the fuzz harness)."""
    import struct

    from _fuzz_support import STATE_INTEGERS

    st = u.get_state()
    data = u.serialize(st)
    u.free_state(st)
    model = _model_offset(data)
    lo, hi = STATE_INTEGERS.get(u.md.coSimulation.modelIdentifier, (0, 0))
    bad = [off for off in range(0, len(data) - model - 7, 8) if not lo <= off < hi
           and not math.isfinite(struct.unpack_from("<d", data, model + off)[0])]
    assert not bad, (what, "non-finite doubles at model offsets", bad[:8])


def case_deserialize_reuse(fmu: str) -> None:
    """fmi2DeSerializeFMUstate with *FMUstate: a state of this instance is overwritten in
    place; a pointer the instance never made (uninitialised) gets a new state, never
    dereferenced."""
    from ctypes import byref, c_ubyte, c_void_p, create_string_buffer

    u = Unit(fmu)
    u.init()
    drive(u, 0, 10)
    st = u.get_state()
    data = u.serialize(st)
    drive(u, 10, 5)
    s, c = u.s, u.s.component
    fn = s.fmi2DeSerializeFMUstate if u.version == 2 else s.fmi3DeserializeFMUState
    buf = (create_string_buffer(data, len(data)) if u.version == 2
           else (c_ubyte * len(data)).from_buffer_copy(data))
    own = c_void_p(st.value if hasattr(st, "value") else st)
    fn(c, buf, len(data), byref(own))
    assert own.value == (st.value if hasattr(st, "value") else st)  # overwritten in place
    garbage = c_void_p(0xDEADBEEF0)
    fn(c, buf, len(data), byref(garbage))
    assert garbage.value not in (None, 0xDEADBEEF0)
    u.set_state(garbage)
    u.free_state(garbage)
    u.free_state(st)
    u.close()


def case_reference_overflow(fmu: str) -> None:
    """A Reference whose finite parameters overflow an output (amplitude 1e308, omega 1e10):
    the step discards naming the output; the latched instance still accepts its own state."""
    u = Unit(fmu)
    u.init(**{"amplitude[1]": 1e308, "omega[1]": 1e10})
    fails(u.step, 0.0, 1e-3, status=2)
    assert any(s == 2 and "ref[1]" in m and "not finite" in m for s, m in u.messages), \
        u.messages
    st = u.get_state()
    st2 = u.deserialize(u.serialize(st))
    u.set_state(st2)
    u.free_state(st)
    u.free_state(st2)
    u.close()


CASES = {name[5:]: f for name, f in globals().items() if name.startswith("case_")}

if __name__ == "__main__":
    for case in sys.argv[1].split(","):
        CASES[case](*sys.argv[2:])
    print("ok")

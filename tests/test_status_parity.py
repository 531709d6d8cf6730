"""Status parity: one table of FMI 2.0 call sequences run against both kinds of an FMU (the
pythonfmu FMU with the project's export library, and the native C FMU of the same name); every
sequence must answer the same statuses and flags in both (issues 18 and 21).

Each row of ``CASES`` is a function of one instance (``Raw``: raw fmi2 calls through fmpy's
FMU2Slave, each giving its fmi2Status, never raising) returning the list of what it observed.
Both kinds run the whole table in a subprocess of their own (``python tests/test_status_parity.py
KIND FMU``: a crash of an FMU cannot take pytest down) and the observations are compared row by
row. Where the kinds still differ, the row is listed in ``DIFFERENCES`` with what each kind
answers: asserted exactly, so the difference is visible here and the test fails when either
side changes.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3
DO_STEP_STATUS, PENDING_STATUS, LAST_SUCCESSFUL_TIME, TERMINATED = 0, 1, 2, 3
H = 1e-3

#: name -> (an input to make non-finite, a parameter and a value the model refuses, the
#: words of the refusal)
FMUS = {
    "TwoLinkArm": ("u[1]", ("m1", -1.0), "m1"),
    "IT2AFSTC": ("q[1]", ("lambda[1]", 0.0), "lambda[1]"),
    "Sensor": ("dq[2]", ("noise_q[1]", -1.0), "noise_std"),
}


class Raw:
    """One FMI 2.0 instance; every call returns the fmi2Status of its (last) FMI function, a
    warning included (fmpy raises above a warning only: its ``_call`` is replaced here)."""

    def __init__(self, fmu: str, name: str) -> None:
        import ctypes

        from fmpy import calloc, extract, free, read_model_description
        from fmpy.fmi2 import (
            FMU2Slave,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        self.md = read_model_description(fmu)
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.messages: list[tuple[int, str]] = []

        def logger(env, inst, status, category, message):
            self.messages.append((status, message.decode(errors="replace")))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._cb = cb
        self.s = FMU2Slave(guid=self.md.guid, unzipDirectory=extract(fmu),
                           modelIdentifier=self.md.coSimulation.modelIdentifier,
                           instanceName=name)
        self.s.instantiate(callbacks=cb, loggingOn=False)
        self.last = OK

        def raw_call(fname: str, *args):
            f = self.s._functions[fname]
            res = f(*args)
            if f.restype == ctypes.c_int:
                self.last = int(res)
            return res

        self.s._call = raw_call
        self.input, (self.param, self.bad), self.words = FMUS[self.md.modelName]

    def call(self, fn: Callable, *args) -> int:
        self.last = OK
        fn(*args)
        return self.last

    def status(self, kind: int, which: str = "Boolean") -> list:
        """[status, value] of fmi2Get<which>Status(kind) (value None unless OK)."""
        import ctypes

        from fmpy.fmi2 import fmi2Boolean, fmi2Real, fmi2Status, fmi2String

        ctype = {"Boolean": fmi2Boolean, "": fmi2Status, "Real": fmi2Real,
                 "String": fmi2String, "Integer": ctypes.c_int}[which]
        value = ctype()
        fn = getattr(self.s.dll, f"fmi2Get{which}Status")
        fn.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.POINTER(ctype)]
        fn.restype = ctypes.c_int
        st = fn(self.s.component, kind, ctypes.byref(value))
        v = value.value if st == OK else None
        return [st, v.decode() if isinstance(v, bytes) else v]

    def flags(self) -> list:
        """(terminated, doStep status) as the host asks after a step."""
        return [self.status(TERMINATED), self.status(DO_STEP_STATUS, "")]

    def init(self, **params: float) -> list[int]:
        st = [self.call(self.s.setupExperiment, None, 0.0),
              self.call(self.s.enterInitializationMode)]
        st += [self.set(n, v) for n, v in params.items()]
        return [*st, self.call(self.s.exitInitializationMode)]

    def set(self, name: str, value: float) -> int:
        return self.call(self.s.setReal, [self.vr[name]], [value])

    def step(self, k: int) -> int:
        return self.call(self.s.doStep, k * H, H)

    def get(self, name: str) -> int:
        return self.call(self.s.getReal, [self.vr[name]])


# ------------------------------------------------------------------ the table


def latched_failure(u: Raw) -> list:
    """A non-finite input: the step discards, every later one too; terminated is true and the
    doStep status is a discard (the host must stop)."""
    out = [u.init(), u.step(0), u.flags()]
    out += [u.set(u.input, math.nan), u.step(1), u.set(u.input, 0.0), u.step(2), u.flags()]
    return out + [u.get(u.input), u.call(u.s.terminate), u.flags()]


def pending(u: Raw) -> list:
    """doStep is synchronous: no pending status, cancelStep refused, last time reported."""
    out = [u.init(), u.step(0), u.status(PENDING_STATUS, "String"),
           u.status(PENDING_STATUS, ""), u.status(PENDING_STATUS, "Integer"),
           u.status(LAST_SUCCESSFUL_TIME, "Real")[0], u.call(u.s.cancelStep)]
    return out + [u.step(1)]


def out_of_order(u: Raw) -> list:
    """Calls out of the FMI 2.0 life cycle: fmi2Error, nothing changes."""
    out = [u.step(0), u.call(u.s.terminate), u.call(u.s.exitInitializationMode)]
    out += [u.call(u.s.setupExperiment, None, 0.0), u.call(u.s.enterInitializationMode),
            u.call(u.s.setupExperiment, None, 0.0), u.call(u.s.enterInitializationMode),
            u.step(0), u.call(u.s.exitInitializationMode), u.call(u.s.exitInitializationMode),
            u.call(u.s.setupExperiment, None, 0.0), u.step(0), u.flags()]
    return out


def wrong_references(u: Raw) -> list:
    """Unknown value references and ones of another type: fmi2Error, the instance healthy."""
    out = [u.init(), u.call(u.s.getReal, [99999]), u.call(u.s.setReal, [99999], [1.0]),
           u.call(u.s.getInteger, [u.vr[u.input]]), u.call(u.s.setInteger, [u.vr[u.input]], [1]),
           u.call(u.s.getBoolean, [u.vr[u.input]])]
    return out + [u.step(0), u.flags()]


def bad_parameter(u: Raw) -> list:
    """A refused parameter value: exitInitializationMode is fmi2Error naming it; then only
    reset (or free) is accepted; after reset the instance runs."""
    out = [u.init(**{u.param: u.bad})]
    named = any(s == ERROR and u.words in m for s, m in u.messages)
    out += [named, u.step(0), u.flags(), u.set(u.input, 0.0), u.call(u.s.terminate),
            u.call(u.s.getFMUstate), u.call(u.s.reset), u.init(), u.step(0), u.flags()]
    return out


def after_terminate(u: Raw) -> list:
    """After terminate: gets and states allowed; steps, sets and another terminate refused."""
    out = [u.init(), u.step(0), u.call(u.s.terminate), u.step(1), u.set(u.input, 0.0),
           u.get(u.input), u.flags(), u.call(u.s.terminate), u.call(u.s.getFMUstate)]
    return out


def after_reset(u: Raw) -> list:
    """Reset after a latched failure: a fresh instance (flags clear, runs again)."""
    out = [u.init(), u.set(u.input, math.nan), u.step(0), u.flags(), u.call(u.s.reset),
           u.flags(), u.step(0), u.init(), u.step(0), u.step(1), u.flags()]
    return out


def state_restores_failure_flag(u: Raw) -> list:
    """An FMU state from before the failure clears it; the failed state brings it back."""
    out = [u.init(), u.step(0)]
    good = u.s.getFMUstate()
    out += [u.set(u.input, math.inf), u.step(1), u.flags()]
    bad = u.s.getFMUstate()
    out += [u.set(u.input, 0.0), u.call(u.s.setFMUstate, good), u.flags(), u.step(1)]
    out += [u.call(u.s.setFMUstate, bad), u.flags(), u.step(2)]
    return out + [u.call(u.s.freeFMUstate, good), u.call(u.s.freeFMUstate, bad)]


def bad_start_time(u: Raw) -> list:
    """A start time that is not finite: fmi2Error naming it, nothing changes (found by the
    export library's fuzzer: the pythonfmu FMU took startTime = NaN into its states)."""
    out = [u.call(u.s.setupExperiment, None, math.nan),
           any(s == ERROR and "startTime = nan is not finite" in m for s, m in u.messages),
           u.call(u.s.setupExperiment, None, -math.inf)]
    return out + [u.init(), u.step(0), u.flags()]


def setting_by_causality(u: Raw) -> list:
    """Setting an output before and after initialization, a fixed parameter after it."""
    names = [v.name for v in u.md.modelVariables]
    output = next(n for n in names if u.md.modelVariables[names.index(n)].causality == "output")
    fixed = next(v.name for v in u.md.modelVariables if v.causality == "parameter"
                 and v.variability == "fixed" and v.type == "Real")
    out = [u.set(output, 1.0), u.init(), u.set(output, 1.0), u.set(fixed, 1.0)]
    return out + [u.step(0)]


def step_arguments(u: Raw) -> list:
    """doStep with a non-finite step size, a non-finite time, a huge step (IT2AFSTC: fmi2OK
    in both kinds, with learned rates that overflow: issue 21's "OK while dead", a model
    matter outside the export library)."""
    out = [u.init(), u.call(u.s.doStep, 0.0, math.nan), u.call(u.s.doStep, 0.0, -H),
           u.call(u.s.doStep, math.nan, H)]
    return out + [u.call(u.s.doStep, 0.0, 1e300), u.flags()]


CASES: dict[str, Callable[[Raw], list]] = {
    f.__name__: f for f in (latched_failure, pending, out_of_order, wrong_references,
                            bad_parameter, after_terminate, after_reset,
                            state_restores_failure_flag, bad_start_time, setting_by_causality,
                            step_arguments)}

#: (FMU, case) -> {kind: observations} where the kinds still differ: none (setting an output
#: is refused by both kinds at any time, a fixed parameter after initialization too).
DIFFERENCES: dict[tuple[str, str], dict[str, list]] = {}


def run_table(fmu: str) -> dict[str, list]:
    """Every case on a fresh instance of ``fmu``."""
    out = {}
    for name, case in CASES.items():
        u = Raw(fmu, name)
        out[name] = json.loads(json.dumps(case(u)))
        u.s.freeInstance()
    return out


# ------------------------------------------------------------------ the tests

if __name__ != "__main__":
    import pytest

    pytestmark = pytest.mark.fmu

    def _observe(kind: str, name: str) -> dict[str, list]:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        if kind == "pythonfmu":
            from _fmu_support import built_fmus

            fmu = built_fmus() / f"{name}.fmu"
        else:
            from _native_support import native_fmus

            fmu = native_fmus() / "native" / f"{name}.fmu"
        proc = subprocess.run([sys.executable, __file__, str(fmu)], capture_output=True,
                              text=True, timeout=300, cwd=str(ROOT))
        assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
        return json.loads(proc.stdout.split("RESULT ", 1)[1])

    @pytest.fixture(scope="module", params=sorted(FMUS))
    def both(request) -> tuple[str, dict, dict]:
        name = request.param
        return name, _observe("pythonfmu", name), _observe("native", name)

    @pytest.mark.parametrize("case", list(CASES))
    def test_both_kinds_answer_the_same(both, case):
        name, py, native = both
        known = DIFFERENCES.get((name, case))
        if known is not None:
            assert {"pythonfmu": py[case], "native": native[case]} == known
        else:
            assert py[case] == native[case], (name, case, py[case], native[case])

    def test_the_table_sees_the_failures(both):
        """The rows observe what they claim (not two kinds agreeing on nothing)."""
        _, py, _ = both
        lat = py["latched_failure"]
        assert lat[1] == OK and lat[2] == [[OK, False], [OK, OK]], lat
        assert lat[4] == DISCARD and lat[6] == DISCARD and lat[7] == [[OK, True], [OK, DISCARD]]
        bad = py["bad_parameter"]
        assert bad[0][-1] == ERROR and bad[1] is True and bad[2] == ERROR, bad
        assert bad[7] == OK and bad[8][-1] == OK and bad[9] == OK, bad
        assert py["out_of_order"][:3] == [ERROR] * 3
        assert py["bad_start_time"][:3] == [ERROR, True, ERROR], py["bad_start_time"]
        st = py["state_restores_failure_flag"]
        assert st[4][0] == [OK, True] and st[7][0] == [OK, False] and st[8] == OK, st
        assert st[10][0] == [OK, True] and st[11] == DISCARD, st


if __name__ == "__main__":
    print("RESULT " + json.dumps(run_table(sys.argv[1])))

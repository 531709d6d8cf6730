"""The master's components: one loaded FMU each (FMI 2.0 or 3.0 Co-Simulation), its model
description, its log and its calls, behind one small interface.

* :func:`extract_fmu`: safe extraction, once per process and file version;
* :func:`load_model_description`: the description, after the DOCTYPE, name and GUID checks;
* :func:`make_unit`: a :class:`Unit2` (fmpy's ``FMU2Slave``) or :class:`Unit3` (fmpy's
  ``FMU3Slave``) by the description's ``fmiVersion``;
* :func:`bus_type`: the type a variable travels as between components (``"Real"``,
  ``"Integer"``, ``"Boolean"``): FMI 2.0 Real / Integer / Boolean, FMI 3.0 Float64 / Int32 /
  Boolean; a mixed FMI 2.0/3.0 system connects Real to Float64 and Integer to Int32.

Log lines of every instance go through one process-wide callback per FMI version, routed to
the unit's buffer by the environment pointer the FMU passes back (FMI 2.0
``componentEnvironment``, FMI 3.0 ``instanceEnvironment``): fmpy's FMI 2.0 logger proxy is
process-wide.
"""

from __future__ import annotations

import atexit
import ctypes
import hashlib
import os
import shutil
import tempfile
from collections import deque
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from .bounds import check_value
from .safe_archive import ArchiveError, UnsafeXMLError, check_xml_file, safe_extract

__all__ = [
    "MasterError",
    "STATUS_NAMES",
    "BUS_TYPES",
    "Unit",
    "Unit2",
    "Unit3",
    "bus_type",
    "extract_fmu",
    "load_model_description",
    "log_tail",
    "make_unit",
    "settable",
    "convert_value",
    "array_size",
]

STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")

#: the types values travel as on the master's buses, with their numpy dtype
BUS_TYPES = ("Real", "Integer", "Boolean")
BUS_NP = {"Real": np.float64, "Integer": np.int32, "Boolean": np.int32}
_FMI3_BUS = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean"}
_FMI3_NAME = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}


class MasterError(Exception):
    """A system that cannot be run: the message names the element at fault."""


def bus_type(v: Any) -> str | None:
    """``"Real"``, ``"Integer"`` or ``"Boolean"`` for a scalar variable the master can connect
    and record (FMI 2.0 Real/Integer/Boolean, FMI 3.0 Float64/Int32/Boolean), else None."""
    if getattr(v, "dimensions", None):
        return None
    if v.type in BUS_TYPES:
        return v.type
    return _FMI3_BUS.get(v.type)


# --------------------------------------------------------------------------------------------
# FMU extraction (once per process and file version)

_FMU_CACHE: dict[tuple[str, int, int], Path] = {}
_FMU_TMP: list[Path] = []


def extract_fmu(path: str | os.PathLike) -> Path:
    """Extract an FMU safely (see :func:`cosim.engine.safe_archive.safe_extract`) into a per-process
    cache folder and return it; the same file (path, size, mtime) is extracted only once."""
    p = Path(path)
    if not p.is_file():
        raise MasterError(f"FMU {p} not found")
    st = p.stat()
    key = (str(p.resolve()), st.st_size, st.st_mtime_ns)
    hit = _FMU_CACHE.get(key)
    if hit is not None and hit.is_dir():
        return hit
    if not _FMU_TMP:
        d = Path(tempfile.mkdtemp(prefix="cosim-fmu-"))
        _FMU_TMP.append(d)
        atexit.register(shutil.rmtree, d, True)
    digest = hashlib.sha256(f"{key}".encode()).hexdigest()[:16]
    target = _FMU_TMP[0] / f"{p.stem}-{digest}"
    if target.exists():
        shutil.rmtree(target)
    try:
        safe_extract(p, target)
    except ArchiveError as e:
        raise MasterError(str(e)) from None
    _FMU_CACHE[key] = target
    return target


def load_model_description(unzipdir: str | os.PathLike, label: str = "FMU",
                           check_names: bool = True):
    """Read ``modelDescription.xml`` from an extracted FMU after the DOCTYPE/ENTITY check.

    With ``check_names`` (the master), also refuse what must never reach the loader: a
    ``modelIdentifier`` or slave module that is not a plain name inside the folder
    (:func:`cosim.engine.fmu_checks.check_fmu_names`), a GUID that is not the binary's
    (:func:`cosim.engine.fmu_checks.check_guid`), more than ``MAX_VARIABLES`` variables."""
    from fmpy import read_model_description

    from .fmu_checks import MAX_VARIABLES, check_fmu_names, check_guid

    md_path = Path(unzipdir) / "modelDescription.xml"
    if not md_path.is_file():
        raise MasterError(f"{label}: no modelDescription.xml")
    try:
        check_xml_file(md_path)
        md = read_model_description(str(md_path))
    except UnsafeXMLError as e:
        raise MasterError(f"{label}: {e}") from None
    except Exception as e:
        raise MasterError(f"{label}: invalid modelDescription.xml: {e}") from None
    if not check_names:
        return md
    if len(md.modelVariables) > MAX_VARIABLES:
        raise MasterError(f"{label}: {len(md.modelVariables)} model variables exceed the "
                          f"limit of {MAX_VARIABLES}")
    if md.coSimulation is not None:
        try:
            check_fmu_names(unzipdir, md, label)
        except ArchiveError as e:
            raise MasterError(str(e)) from None
        mismatch = check_guid(unzipdir, md, label)
        if mismatch:
            raise MasterError(mismatch)
    return md


# --------------------------------------------------------------------------------------------
# logging: one callback per FMI version and process, routed by the environment pointer

_LOG_SINKS: dict[int, deque] = {}
_LOGGERS: dict[int, Any] = {}


def _register_log_sink(sink: deque) -> int:
    """A fresh environment key (> 0) routing log lines to ``sink``."""
    key = len(_LOG_SINKS) + 1
    _LOG_SINKS[key] = sink
    return key


def _append_log(env: Any, status: int, category: bytes | None, message: bytes | None) -> None:
    try:
        sink = _LOG_SINKS.get(env or 0)
        if sink is None:
            return
        label = STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status)
        cat = category.decode("utf-8", "replace") if category else ""
        msg = message.decode("utf-8", "replace") if message else ""
        sink.append(f"[{label}] {cat}: {msg}".rstrip())
    except Exception:  # never let an exception cross the C boundary
        pass


def _shared_logger(fmi: int):
    """The one FMI ``fmi`` logger callback of this process."""
    if fmi not in _LOGGERS:
        if fmi == 2:
            from fmpy.fmi2 import fmi2CallbackLoggerTYPE

            def logger2(env, instance, status, category, message):
                _append_log(env, status, category, message)

            _LOGGERS[2] = fmi2CallbackLoggerTYPE(logger2)
        else:
            from fmpy.fmi3 import fmi3LogMessageCallback

            def logger3(env, status, category, message):
                _append_log(env, status, category, message)

            _LOGGERS[3] = fmi3LogMessageCallback(logger3)
    return _LOGGERS[fmi]


def log_tail(log: Iterable[str], n: int = 10) -> str:
    """The last ``n`` log lines, formatted for a failure message ("" when there are none)."""
    lines = list(log)[-n:]
    if not lines:
        return ""
    return "\n  last log lines:\n    " + "\n    ".join(lines)


# --------------------------------------------------------------------------------------------
# values

def settable(v: Any) -> bool:
    """True when the master may set ``v`` before initialisation (parameter, input, or a
    start value with initial exact/approx)."""
    if v.variability == "constant":
        return False
    if v.causality in ("parameter", "structuralParameter", "input"):
        return True
    return v.initial in ("exact", "approx")


def array_size(unit: Unit, v: Any) -> int:
    """The number of values of ``v`` (1 for a scalar; FMI 3.0 arrays: the product of its
    dimensions, a dimension given by a structural parameter taken at its start value)."""
    dims = getattr(v, "dimensions", None) or []
    n = 1
    for d in dims:
        if d.start not in (None, ""):
            size = int(d.start)
        else:
            ref = d.variable or unit.by_vr.get(d.valueReference)
            size = int(ref.start) if ref is not None and ref.start not in (None, "") else 0
        n *= size
    return n


def convert_value(unit: Unit, v: Any, value: Any, label: str) -> Any:
    """``value`` for variable ``v`` of ``unit`` checked and converted (see
    :func:`cosim.engine.bounds.check_value`); an FMI 3.0 array takes a sequence (or a
    whitespace/comma-separated string, not for String arrays) of exactly its size."""
    field = f"parameter {label}"
    try:
        if getattr(v, "dimensions", None):
            n = array_size(unit, v)
            if isinstance(value, str) and v.type != "String":
                value = value.replace(",", " ").split()
            try:
                items = list(value)
            except TypeError:
                raise ValueError(f"{field} = {value!r}: an array of {n} values") from None
            if len(items) != n:
                raise ValueError(f"{field}: {len(items)} values given, the array has {n}")
            return [check_value(v, x, f"{field}[{i + 1}]") for i, x in enumerate(items)]
        return check_value(v, value, field)
    except ValueError as e:
        raise MasterError(str(e)) from None


# --------------------------------------------------------------------------------------------
# units

class Unit:
    """One component: its FMU, model description and loaded library (FMI-version neutral
    part; :class:`Unit2` and :class:`Unit3` hold the calls).

    Attributes
    ----------
    fmi : int
        2 or 3.
    fn : dict
        The FMU's C functions as fmpy loaded them (called directly by the run loop).
    """

    fmi = 0

    def __init__(self, name: str, fmu: Path, md: Any, unzipdir: Path, log_lines: int):
        self.name = name
        self.fmu = fmu
        self.unzipdir = unzipdir
        self.md = md
        self.vars = {v.name: v for v in md.modelVariables}
        self.by_vr = {v.valueReference: v for v in md.modelVariables}  # FMI 3.0: unique
        self.log: deque[str] = deque(maxlen=log_lines)
        self._env_key = _register_log_sink(self.log)
        self.instantiated = False
        self.fatal = False
        self.slave: Any = None
        self.fn: dict[str, Any] = {}

    def var(self, vname: str, what: str):
        """The variable ``vname``, or MasterError naming ``what``, the component and it."""
        v = self.vars.get(vname)
        if v is None:
            raise MasterError(f"{what}: component {self.name} has no variable {vname!r}")
        return v

    def function_name(self, what: str, t: str = "Real") -> str:
        """The FMI function for ``what`` (``"Get"``, ``"Set"``, ``"DoStep"``, ...) on bus
        type ``t``: ``fmi2GetReal``, ``fmi3GetFloat64``, ``fmi3DoStep``."""
        if what in ("Get", "Set"):
            return f"fmi{self.fmi}{what}{t if self.fmi == 2 else _FMI3_NAME[t]}"
        return f"fmi{self.fmi}{what}"

    @property
    def component(self) -> Any:
        """The instance pointer (None when not instantiated)."""
        return self.slave.component

    def _load_error(self, e: Exception) -> MasterError:
        return MasterError(f"component {self.name}: cannot load {self.fmu.name}: {e}")

    def free(self, terminate: bool) -> None:
        """Terminate (when asked) and free the instance; after a Fatal status nothing more
        is called (FMI: no function may be called after Fatal; pythonfmu FMUs crash the
        interpreter later when freed after a fatal exception): the instance is leaked."""
        if not self.instantiated:
            return
        if self.fatal:
            self.instantiated = False
            return
        c = self.slave.component
        p = f"fmi{self.fmi}"
        if terminate:
            self.fn[f"{p}Terminate"](c)
        self.fn[f"{p}FreeInstance"](c)
        self.instantiated = False
        self.slave.component = None

    def exit_initialization(self) -> int:
        """``ExitInitializationMode``: the FMI status."""
        return self.fn[f"fmi{self.fmi}ExitInitializationMode"](self.slave.component)

    @property
    def can_save_state(self) -> bool:
        """The model description declares ``canGetAndSetFMUstate`` (FMI 3.0:
        ``canGetAndSetFMUState``)."""
        cs = self.md.coSimulation
        return bool(getattr(cs, "canGetAndSetFMUstate", False)
                    or getattr(cs, "canGetAndSetFMUState", False))

    def _state_call(self, what: str, *args: Any) -> Any:
        from fmpy.fmi1 import FMICallException

        try:
            return getattr(self.slave, what)(*args)
        except FMICallException as e:
            raise MasterError(f"component {self.name}: {e}" + log_tail(self.log)) from None

    def get_state(self) -> Any:
        """A new FMU state of the instance (fmi2GetFMUstate / fmi3GetFMUState)."""
        return self._state_call("getFMUState")

    def set_state(self, state: Any) -> None:
        """Set the instance to ``state`` (fmi2SetFMUstate / fmi3SetFMUState)."""
        self._state_call("setFMUState", state)

    def free_state(self, state: Any) -> None:
        """Free ``state`` (fmi2FreeFMUstate / fmi3FreeFMUState) while the instance lives."""
        if self.instantiated and not self.fatal:
            self._state_call("freeFMUState", state)


class Unit2(Unit):
    """An FMI 2.0 Co-Simulation component on fmpy's ``FMU2Slave``."""

    fmi = 2

    def __init__(self, name: str, fmu: Path, md: Any, unzipdir: Path, log_lines: int):
        from fmpy.fmi2 import FMU2Slave

        super().__init__(name, fmu, md, unzipdir, log_lines)
        try:
            self.slave = FMU2Slave(guid=md.guid, unzipDirectory=str(unzipdir),
                                   modelIdentifier=md.coSimulation.modelIdentifier,
                                   instanceName=name)
        except Exception as e:
            raise self._load_error(e) from None
        self.fn = self.slave._functions
        self.callbacks = self._make_callbacks()

    def _make_callbacks(self):
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
        )

        cb = fmi2CallbackFunctions()
        cb.logger = _shared_logger(2)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        cb.componentEnvironment = ctypes.c_void_p(self._env_key)
        try:
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(cb))
        except Exception:  # pragma: no cover - the proxy only formats variadic arguments
            pass
        return cb

    def instantiate(self, logging_on: bool) -> None:
        """``fmi2Instantiate`` with the routed logger."""
        if self.fatal:
            raise MasterError(f"component {self.name}: its FMU returned fmi2Fatal in an earlier "
                              "run and cannot be used again in this process")
        try:
            self.slave.instantiate(callbacks=self.callbacks, loggingOn=logging_on)
        except Exception as e:
            raise MasterError(f"component {self.name}: fmi2Instantiate failed ({e})"
                              + log_tail(self.log)) from None
        self.instantiated = True

    def initialize(self, settings: list[tuple[Any, Any]], t0: float, stop: float) -> None:
        """``fmi2SetupExperiment``, the values, ``fmi2EnterInitializationMode``."""
        from fmpy.fmi1 import FMICallException

        s = self.slave
        try:
            s.setupExperiment(startTime=t0, stopTime=stop)
            for v, value in settings:
                vr = [v.valueReference]
                if v.type == "Real":
                    s.setReal(vr, [value])
                elif v.type in ("Integer", "Enumeration"):
                    s.setInteger(vr, [value])
                elif v.type == "Boolean":
                    s.setBoolean(vr, [value])
                else:
                    s.setString(vr, [value])
            s.enterInitializationMode()
        except FMICallException as e:
            raise MasterError(f"component {self.name}: {e}" + log_tail(self.log)) from None


class Unit3(Unit):
    """An FMI 3.0 Co-Simulation component on fmpy's ``FMU3Slave`` (instantiated here with
    an ``instanceEnvironment`` that routes its log; no event mode, no early return)."""

    fmi = 3

    def __init__(self, name: str, fmu: Path, md: Any, unzipdir: Path, log_lines: int):
        from fmpy.fmi3 import FMU3Slave

        super().__init__(name, fmu, md, unzipdir, log_lines)
        try:
            self.slave = FMU3Slave(guid=md.guid, unzipDirectory=str(unzipdir),
                                   modelIdentifier=md.coSimulation.modelIdentifier,
                                   instanceName=name)
        except Exception as e:
            raise self._load_error(e) from None
        self.fn = self.slave._functions
        # the out-arguments of fmi3DoStep, made once (the run loop passes them by reference)
        self.step_flags = tuple(ctypes.c_bool() for _ in range(3)) + (ctypes.c_double(),)
        self.step_refs = tuple(ctypes.byref(x) for x in self.step_flags)

    def instantiate(self, logging_on: bool) -> None:
        """``fmi3InstantiateCoSimulation`` with the routed logger."""
        from fmpy.fmi3 import fmi3IntermediateUpdateCallback, fmi3ValueReference

        if self.fatal:
            raise MasterError(f"component {self.name}: its FMU returned fmi3Fatal in an earlier "
                              "run and cannot be used again in this process")
        resources = os.path.join(str(self.unzipdir), "resources") + os.path.sep
        none = (fmi3ValueReference * 0)()
        self._intermediate = fmi3IntermediateUpdateCallback()
        c = self.fn["fmi3InstantiateCoSimulation"](
            self.name.encode("utf-8"), str(self.md.guid).encode("utf-8"),
            resources.encode("utf-8"), False, bool(logging_on), False, False, none, 0,
            ctypes.c_void_p(self._env_key), _shared_logger(3), self._intermediate)
        if not c:
            raise MasterError(f"component {self.name}: fmi3InstantiateCoSimulation failed"
                              + log_tail(self.log))
        self.slave.component = c
        self.instantiated = True

    def initialize(self, settings: list[tuple[Any, Any]], t0: float, stop: float) -> None:
        """The values (arrays as declared), then ``fmi3EnterInitializationMode``."""
        from fmpy.fmi1 import FMICallException

        s = self.slave
        try:
            for v, value in settings:
                vr = [v.valueReference]
                values = value if isinstance(value, list) else [value]
                if v.type == "String":
                    s.setString(vr, [str(x) for x in values])
                else:
                    getattr(s, f"set{v.type}")(vr, values)
            s.enterInitializationMode(startTime=t0, stopTime=stop)
        except FMICallException as e:
            raise MasterError(f"component {self.name}: {e}" + log_tail(self.log)) from None


def make_unit(name: str, fmu: Path, log_lines: int) -> Unit:
    """Extract and describe ``fmu`` and load it as an FMI 2.0 or 3.0 Co-Simulation unit."""
    unzipdir = extract_fmu(fmu)
    md = load_model_description(unzipdir, f"component {name} ({fmu.name})")
    version = str(md.fmiVersion)
    if md.coSimulation is None:
        raise MasterError(f"component {name}: {fmu.name} has no co-simulation interface")
    if version.startswith("2."):
        return Unit2(name, fmu, md, unzipdir, log_lines)
    if version.startswith("3."):
        return Unit3(name, fmu, md, unzipdir, log_lines)
    raise MasterError(f"component {name}: FMI {version} is not supported "
                      "(FMI 2.0 and 3.0 co-simulation)")

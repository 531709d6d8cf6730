"""Thin FMI 2.0 co-simulation adapter shared by every pythonfmu slave of this project (0.7).

The slaves translate FMI variables to and from the pure-numpy controller and plant objects; this
module holds everything that is about pythonfmu and nothing about the models:

* the slave's variable table (:class:`~fmu_export.model_description.Var`), registered with
  pythonfmu and rendered by :func:`~fmu_export.model_description.render_model_description`
  (the ``to_xml`` override: a complete ``modelDescription.xml`` with a GUID fixed by the build);
* error containment (DESIGN.md section 4): a Python exception escaping a callback becomes
  fmi2Error in the export library (``fmu_export/c/fmi2_python_slave.c``), which logs its
  message through the FMI logger and on stderr and leaves the instance usable. A call the
  host should not have made (a value reference of another type or unknown, a set or doStep
  FMI forbids in the current state, a step size that is not > 0, bytes or a state that are not
  a state of this FMU) raises :class:`FmiCallError` *before anything changes*: fmi2Error, the
  instance unchanged and healthy (nothing latched); a bad parameter value makes
  exitInitializationMode raise it (fmi2Error, then only fmi2Reset or fmi2FreeInstance, as the
  native FMUs). A model failure (a bad input value, a failing computation) is a discard:
  :meth:`FmiAdapter.do_step` validates and catches everything, logs a message naming the
  variable and the value through the FMI logger *and* on stderr, latches the failure and
  returns False (fmi2Discard) now and at every later step;
* real FMU state: :meth:`FmiAdapter._get_fmu_state` / :meth:`FmiAdapter._set_fmu_state` save
  and restore every variable and the model's internal state (learned parameters, integrators)
  as a deep, JSON-safe copy (pythonfmu's default keeps a reference to live objects and saves
  registered variables only); the export library serialises that dict with pythonfmu's
  ``_fmu_state_to_bytes`` (JSON).

``fmi2Reset`` is handled by the export library: it constructs a new Python instance, which is the
freshly instantiated state by construction.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable, Sequence
from typing import Any, ClassVar
from xml.etree.ElementTree import Element

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real, String

from .model_description import (
    _TYPES,
    AUTHOR,
    LICENSE,
    UNIT_DEFINITIONS,
    VERSION,
    Var,
    render_model_description,
)

__all__ = [
    "UNIT_DEFINITIONS",
    "FmiAdapter",
    "FmiCallError",
    "FmuFailure",
    "Var",
    "check_finite",
    "check_positive",
    "check_nonnegative",
]


def _is_real(value: Any) -> bool:
    """A JSON number (int or float, not a bool)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _json_type_ok(type_: str, value: Any) -> bool:
    """``value`` (decoded from a state's JSON) has the JSON type of an FMI ``type_`` value."""
    if type_ == "Real":
        return _is_real(value)
    if type_ == "Integer":
        return isinstance(value, int) and not isinstance(value, bool)
    if type_ == "Boolean":
        return isinstance(value, bool)
    return isinstance(value, str)


class FmuFailure(Exception):
    """A problem the slave reports to the host as fmi2Discard (message names variable and value)."""


class FmiCallError(Exception):
    """A call FMI does not allow (wrong or unknown value reference, a call in the wrong state,
    a state that is not one of this FMU): the export library returns fmi2Error and logs the
    message (one line, no traceback: ``fmi_call_error``); the instance is left unchanged."""

    #: read by the export library: an expected refusal, reported without a traceback
    fmi_call_error: ClassVar[bool] = True


def check_finite(name: str, value: float) -> float:
    """Return ``value`` or raise :class:`FmuFailure` naming ``name`` if it is NaN or infinite."""
    if not math.isfinite(value):
        raise FmuFailure(f"{name} = {value!r} is not finite")
    return value


def check_positive(name: str, value: float) -> float:
    """Return ``value`` or raise :class:`FmuFailure` unless it is finite and > 0."""
    if not (math.isfinite(value) and value > 0.0):
        raise FmuFailure(f"parameter {name} = {value!r} is out of range: must be finite and > 0")
    return value


def check_nonnegative(name: str, value: float) -> float:
    """Return ``value`` or raise :class:`FmuFailure` unless it is finite and >= 0."""
    if not (math.isfinite(value) and value >= 0.0):
        raise FmuFailure(f"parameter {name} = {value!r} is out of range: must be finite and >= 0")
    return value


def _dedupe_sys_path(resources: str | None) -> None:
    """Drop repeated copies of ``resources`` on sys.path.

    pythonfmu 0.7.0's own fmi2Instantiate inserted the resources folder at ``sys.path[0]`` each
    time, so a host that instantiated an FMU many times grew sys.path; the project's export
    library adds it once, so this only guards a slave run by another export library. The first
    occurrence stays; the FMU's modules are already imported anyway.
    """
    if not resources:
        return
    try:
        while sys.path.count(resources) > 1:
            idx = len(sys.path) - 1 - sys.path[::-1].index(resources)
            del sys.path[idx]
    except Exception:  # noqa: BLE001 - never fail an instantiation over this
        pass


class FmiAdapter(Fmi2Slave):
    """Base class of the project's slaves: variable table, error containment, deep FMU state.

    Subclasses define :meth:`_variables` (the table), :meth:`_initialize` (build the model
    object from the parameter values, validate them, publish the initial outputs),
    :meth:`_step` (one communication step), and :meth:`_model_state` /
    :meth:`_restore_model_state` (JSON-safe internal state). Values of all variables live in
    ``self.v`` (name -> value).

    Class attributes set by ``build_fmus.py`` in the generated slave script: ``fmu_guid``,
    ``fmu_build`` (dict with python/numpy/pythonfmu versions, source hash, package name).
    """

    fmu_guid: ClassVar[str | None] = None
    fmu_build: ClassVar[dict[str, str]] = {}
    fmu_description: ClassVar[str | None] = None
    fmu_options: ClassVar[dict[str, bool]] = {
        "needsExecutionTool": False,
        "canHandleVariableCommunicationStepSize": True,
        "canInterpolateInputs": False,
        "canBeInstantiatedOnlyOncePerProcess": False,
        "canGetAndSetFMUstate": True,
        "canSerializeFMUstate": True,
    }
    #: (startTime, stopTime, stepSize) of the DefaultExperiment.
    fmu_experiment: ClassVar[tuple[float, float, float]] = (0.0, 20.0, 1e-3)
    fmu_author: ClassVar[str] = AUTHOR
    fmu_license: ClassVar[str] = LICENSE

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        _dedupe_sys_path(kwargs.get("resources"))
        if self.fmu_guid is not None:
            self.guid = self.fmu_guid
        if self.fmu_description is not None:
            self.description = self.fmu_description
        self.version = self.fmu_build.get("version", VERSION)
        self.author = self.fmu_author
        self.license = self.fmu_license
        self.modelName = type(self).__name__
        self.v: dict[str, Any] = {}
        self.phase = "instantiated"  # -> "initialization" -> "running"
        self.failed: str | None = None
        self.start_time = 0.0
        self._grid_step: float | None = None  # the host's nominal step (its first one)
        self._grid_last: tuple = (None, None)  # (t, k) of the last grid lookup
        self.specs: list[Var] = list(self._variables())
        self.spec_by_name: dict[str, Var] = {}
        for spec in self.specs:
            if spec.name in self.spec_by_name:
                raise ValueError(f"duplicate variable name {spec.name}")
            self.spec_by_name[spec.name] = spec
            self.v[spec.name] = spec.coerce(spec.start) if spec.start is not None else (
                0.0 if spec.type == "Real" else 0 if spec.type == "Integer" else False
            )
            self.register_variable(self._make_pyfmu_var(spec), nested=False)
        # Per type: value reference -> name (None for other types), and the set of the value
        # references of inputs, for the get/set fast paths.
        self._names = {t: [sp.name if sp.type == t else None for sp in self.specs]
                       for t in _TYPES}
        self._inputs = {t: frozenset(i for i, sp in enumerate(self.specs)
                                     if sp.type == t and sp.causality == "input")
                        for t in _TYPES}

    # ------------------------------------------------------------------ to be overridden
    def _variables(self) -> Sequence[Var]:
        """The variable table (order = value references)."""
        raise NotImplementedError

    def _initialize(self) -> None:
        """Build the model from ``self.v`` parameters; raise FmuFailure on a bad value."""
        raise NotImplementedError

    #: How far (in steps h0) a time may be from its rounded grid point and still count as it:
    #: a host clock accumulated in floats (``t += h``, as ecos keeps it) drifts by about
    #: ``n^2 eps h`` after n steps, under 1e-3 h for two million steps; further off, the host
    #: has left the grid (a step changed to a non-multiple) and its time is used as given.
    GRID_SLACK: ClassVar[float] = 1e-3

    def _grid_index(self, t: float, h: float) -> int | None:
        """``k = round((t - t0) / h0)``, the whole number of host steps ``t`` stands for
        (``h0`` the host's first step size), or None when ``t`` is more than
        ``GRID_SLACK h0`` away from ``t0 + k h0``."""
        if t == self._grid_last[0]:  # the end of the last step asked for
            return self._grid_last[1]
        if self._grid_step is None:
            self._grid_step = h
        g = self._grid_step
        k = round((t - self.start_time) / g)
        k = k if k >= 0 and abs(t - (self.start_time + k * g)) <= self.GRID_SLACK * g else None
        self._grid_last = (t, k)
        return k

    def grid_time(self, t: float, h: float) -> float:
        """The host's time ``t`` as the grid point ``t0 + k h0`` it stands for.

        DESIGN.md: ``t_k = t0 + k h`` is computed, never accumulated. Hosts differ in how they
        compute it (libcosim counts nanoseconds, so its times and step sizes can be an ulp off
        ``k h``; ecos and fmpy-style loops accumulate ``t += h`` in floats, which drifts by
        more than 1e-9 h after a few seconds): ``t`` is rounded to a whole number of the
        host's first step ``h0``, ``k = round((t - t0) / h0)``, and taken as ``t0 + k h0``, so
        the models see the same times under every master and under the in-process loop. Off
        the grid (more than ``GRID_SLACK h0`` away: a host that changed its step to a
        non-multiple) ``t`` is used as given.
        """
        k = self._grid_index(t, h)
        return t if k is None else self.start_time + k * self._grid_step

    def grid_interval(self, t: float, h: float) -> tuple[float, float]:
        """The step ``[t, t + h]`` on that grid: ``(t0 + k h0, m h0)`` when both ends are grid
        points ``m`` periods apart, else ``(t, h)`` as given."""
        k0, k1 = self._grid_index(t, h), self._grid_index(t + h, h)
        if k0 is None or k1 is None or k1 <= k0:
            return t, h
        return self.start_time + k0 * self._grid_step, (k1 - k0) * self._grid_step

    def _step(self, t: float, h: float) -> None:
        """Advance one communication step; raise FmuFailure (or anything) on a problem."""
        raise NotImplementedError

    def _model_state(self) -> Any:
        """JSON-safe internal state of the model (None before initialization)."""
        return None

    def _restore_model_state(self, state: Any) -> None:
        """Inverse of :meth:`_model_state` (``self.v`` is already restored)."""

    def _initial_outputs(self) -> None:
        """Write the outputs that are valid before the first step into ``self.v``.

        Called at instantiation and on every parameter change before the first step, so that
        calculated outputs are right whenever the host reads them (default: nothing).
        """

    # ------------------------------------------------------------------ registration
    def _make_pyfmu_var(self, spec: Var):
        name = spec.name
        values = self.v

        def getter(_n: str = name) -> Any:
            return values[_n]

        setter: Callable[[Any], None] | None = None
        if spec.causality in ("input", "parameter"):

            def setter(value: Any, _s: Var = spec) -> None:
                self._store(_s, value)

        cls = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}[spec.type]
        causality = {
            "input": Fmi2Causality.input,
            "output": Fmi2Causality.output,
            "parameter": Fmi2Causality.parameter,
            "local": Fmi2Causality.local,
        }[spec.causality]
        variability = getattr(Fmi2Variability, spec.variability)
        return cls(
            name,
            causality=causality,
            variability=variability,
            description=spec.description,
            getter=getter,
            setter=setter,
        )

    def _store(self, spec: Var, value: Any) -> None:
        """Setter body: store the coerced value; never raises for a value (a bad one surfaces
        in do_step); :class:`FmiCallError` for a set FMI forbids (see _check_settable)."""
        self._check_settable(spec)
        try:
            self.v[spec.name] = spec.coerce(value)
            if spec.causality == "parameter" and self.phase != "running":
                self._safe_initial_outputs()
        except Exception as exc:  # noqa: BLE001
            self._note_failure(f"setting {spec.name} = {value!r} failed: {exc}")

    def _safe_initial_outputs(self) -> None:
        try:
            self._initial_outputs()
        except Exception:  # noqa: BLE001 - bad parameters are reported at initialization
            pass

    # ------------------------------------------------------------------ robust get/set
    def _wrong_reference(self, vr: Any, type_name: str) -> FmiCallError:
        """The error for a value reference that is not one of a ``type_name`` variable."""
        def a(type_: str) -> str:
            return f"an {type_}" if type_[0] in "AEIOU" else f"a {type_}"

        n = len(self.specs)
        if isinstance(vr, int) and 0 <= vr < n:
            spec = self.specs[vr]
            what = f"it is {spec.name}, {a(spec.type)}"
        else:
            what = f"this FMU has value references 0 to {n - 1} only"
        return FmiCallError(f"value reference {vr!r} is not {a(type_name)} variable ({what}); "
                            "nothing was read or written")

    def _get(self, vrs: list[int], type_name: str) -> list[Any]:
        names, v = self._names[type_name], self.v
        try:
            if min(vrs, default=0) >= 0:  # a negative index would wrap around
                return [v[names[vr]] for vr in vrs]
        except (IndexError, KeyError, TypeError):  # a wrong reference: the checked path
            pass
        return self._get_checked(vrs, type_name)

    def _get_checked(self, vrs: list[int], type_name: str) -> list[Any]:
        """Values of ``vrs``; :class:`FmiCallError` at the first that is not a
        ``type_name`` variable."""
        specs = self.specs
        nspecs = len(specs)
        out = []
        for vr in vrs:
            if not (isinstance(vr, int) and 0 <= vr < nspecs and specs[vr].type == type_name):
                raise self._wrong_reference(vr, type_name)
            out.append(self.v[specs[vr].name])
        return out

    def get_real(self, vrs: list[int]) -> list[float]:  # noqa: D102 - pythonfmu API
        return self._get(vrs, "Real")

    def get_integer(self, vrs: list[int]) -> list[int]:  # noqa: D102
        return self._get(vrs, "Integer")

    def get_boolean(self, vrs: list[int]) -> list[bool]:  # noqa: D102
        return self._get(vrs, "Boolean")

    def get_string(self, vrs: list[int]) -> list[str]:  # noqa: D102
        return self._get(vrs, "String")

    def _set(self, vrs: list[int], values: list[Any], type_name: str) -> None:
        if type_name == "Real" and self.phase != "terminated" and \
                self._inputs["Real"].issuperset(vrs):
            names, v = self._names["Real"], self.v
            try:  # the common case: the host sets inputs
                for vr, value in zip(vrs, values):
                    v[names[vr]] = float(value)
                return
            except (TypeError, ValueError):
                pass  # a value float() refuses: the checked path stores NaN, never raises
        self._set_checked(vrs, values, type_name)

    def _set_checked(self, vrs: list[int], values: list[Any], type_name: str) -> None:
        """Check every reference first (:class:`FmiCallError`, nothing stored), then store."""
        specs = self.specs
        nspecs = len(specs)
        if self.phase == "terminated":
            raise FmiCallError(f"setting {type_name} variables after fmi2Terminate is not "
                               "allowed (only fmi2Get*, fmi2Reset or fmi2FreeInstance may "
                               "follow); nothing was written")
        for vr in vrs:
            if not (isinstance(vr, int) and 0 <= vr < nspecs and specs[vr].type == type_name):
                raise self._wrong_reference(vr, type_name)
            self._check_settable(specs[vr])
        for vr, value in zip(vrs, values):
            spec = specs[vr]
            if spec.causality == "input":
                self.v[spec.name] = spec.coerce(value)
            elif spec.causality == "parameter":
                self._store(spec, value)
            else:
                self.log(
                    f"{self.instance_name}: {spec.name} is an {spec.causality}; "
                    f"setting it to {value!r} is ignored",
                    Fmi2Status.warning,
                )

    def _check_settable(self, spec: Var) -> None:
        """:class:`FmiCallError` for a set this FMU refuses: an output or local at any time
        (as the native FMUs), and once the model runs anything but inputs and tunable
        parameters (FMI 2.0 CS state machine)."""
        if spec.causality == "input":
            return
        if spec.causality != "parameter" and self.phase != "running":  # as the native FMUs
            raise FmiCallError(f"{spec.name} is an {spec.causality}; setting it is not allowed "
                               "(only inputs and parameters); nothing was written")
        if self.phase != "running":
            return
        if spec.causality != "parameter":
            raise FmiCallError(f"{spec.name} is an {spec.causality}; setting it after "
                               "initialization is not allowed (only inputs and tunable "
                               "parameters); nothing was written")
        if spec.variability == "fixed":
            raise FmiCallError(f"parameter {spec.name} is fixed; setting it after "
                               "initialization is not allowed; nothing was written")

    def set_real(self, vrs: list[int], values: list[float]) -> None:  # noqa: D102
        self._set(vrs, values, "Real")

    def set_integer(self, vrs: list[int], values: list[int]) -> None:  # noqa: D102
        self._set(vrs, values, "Integer")

    def set_boolean(self, vrs: list[int], values: list[bool]) -> None:  # noqa: D102
        self._set(vrs, values, "Boolean")

    def set_string(self, vrs: list[int], values: list[str]) -> None:  # noqa: D102
        self._set(vrs, values, "String")

    # ------------------------------------------------------------------ failure handling
    def _note_failure(self, message: str) -> None:
        """Latch a failure (first message wins), log it with status discard and on stderr."""
        text = f"{type(self).__name__} instance '{self.instance_name}': {message}"
        if self.failed is None:
            self.failed = text
        try:
            self.log(text, Fmi2Status.discard)
        except Exception:  # noqa: BLE001
            pass
        try:
            print(text, file=sys.stderr, flush=True)
        except Exception:  # noqa: BLE001
            pass

    def warn(self, text: str) -> None:
        """Log ``text`` with status warning through the FMI logger and on stderr (visible
        with logging off); never raises."""
        try:
            self.log(text, Fmi2Status.warning)
        except Exception:  # noqa: BLE001
            pass
        try:
            print(text, file=sys.stderr, flush=True)
        except Exception:  # noqa: BLE001
            pass

    # ------------------------------------------------------------------ FMI life cycle
    def setup_experiment(self, start_time: float, stop_time: float | None = None,
                         tolerance: float | None = None) -> None:  # noqa: D102
        try:
            self.start_time = float(start_time)
            self._grid_last = (None, None)
        except Exception as exc:  # noqa: BLE001
            self._note_failure(f"setup_experiment failed: {exc}")

    def enter_initialization_mode(self) -> None:  # noqa: D102
        self.phase = "initialization"
        self._safe_initial_outputs()

    def exit_initialization_mode(self) -> None:  # noqa: D102
        try:
            self._initialize()
        except Exception as exc:  # noqa: BLE001 - a bad parameter: fmi2Error, as the native FMUs
            raise FmiCallError(f"{type(self).__name__} instance '{self.instance_name}': "
                               f"initialization failed: {exc}; the instance accepts fmi2Reset "
                               "or fmi2FreeInstance") from None
        self.phase = "running"

    def do_step(self, current_time: float, step_size: float) -> bool:
        """One communication step; False (fmi2Discard) on a model failure, latched.

        A call FMI does not allow (after fmi2Terminate, before fmi2ExitInitializationMode, a
        step size that is not finite and > 0) raises :class:`FmiCallError` (fmi2Error) and
        changes nothing."""
        if self.phase == "terminated":
            raise FmiCallError(f"doStep at t = {current_time!r} after fmi2Terminate is not "
                               "allowed (only fmi2Reset or fmi2FreeInstance may follow)")
        if self.phase != "running":
            raise FmiCallError(f"doStep at t = {current_time!r} before "
                               "fmi2ExitInitializationMode is not allowed")
        if not (math.isfinite(step_size) and step_size > 0.0):
            raise FmiCallError(f"doStep at t = {current_time!r}: communication step size "
                               f"{step_size!r} is out of range: must be finite and > 0")
        if not math.isfinite(current_time + step_size):  # as the native FMUs
            raise FmiCallError(f"doStep: currentCommunicationPoint + communicationStepSize = "
                               f"{current_time!r} + {step_size!r} = "
                               f"{current_time + step_size!r} is not finite")
        if self.failed is not None:
            self._note_failure(f"step at t = {current_time!r} refused: the instance failed earlier "
                               f"({self.failed})")
            return False
        try:
            self._step(current_time, step_size)
            self._check_outputs()
            return True
        except (FmuFailure, ValueError) as exc:  # a model failure, named by the model
            self._note_failure(f"t = {current_time!r}: {exc}")
        except Exception as exc:  # noqa: BLE001 - never let anything escape to pythonfmu
            self._note_failure(f"t = {current_time!r}: {type(exc).__name__}: {exc}")
        return False

    def _check_outputs(self) -> None:
        """An OK step leaves every Real output finite (FmuFailure naming the first that is
        not: the step is a discard, latched, as in the native FMUs)."""
        for name in self._real_outputs:
            x = self.v[name]
            if not math.isfinite(x):
                raise FmuFailure(f"the step left output {name} = {x!r}, not finite")

    @property
    def _real_outputs(self) -> list[str]:
        names = self.__dict__.get("_real_output_names")
        if names is None:
            names = [s.name for s in self.specs if s.causality == "output" and s.type == "Real"]
            self.__dict__["_real_output_names"] = names
        return names

    def terminate(self) -> None:  # noqa: D102
        self.phase = "terminated"

    # ------------------------------------------------------------------ FMU state
    def _get_fmu_state(self) -> dict[str, Any]:
        """Deep JSON-safe snapshot of all variables, life-cycle flags and the model state
        (an exception here is fmi2Error from the export library; nothing changes)."""
        state = {
            "v": dict(self.v),
            "phase": self.phase,
            "failed": self.failed,
            "start_time": self.start_time,
            "model": self._model_state(),
        }
        return json.loads(json.dumps(state))

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> dict[str, Any]:
        """Decode a serialized state; bytes that are not one raise :class:`FmiCallError`
        (fmi2Error, no state created, the instance untouched)."""
        try:
            decoded = json.loads(bytes(state).decode("utf-8"))
        except Exception as exc:  # noqa: BLE001 - garbage bytes
            raise FmiCallError(f"deserializing the FMU state refused: {len(state)} bytes that "
                               f"are not a serialized state ({type(exc).__name__}: {exc})"
                               ) from None
        if not (isinstance(decoded, dict) and "v" in decoded):
            raise FmiCallError("deserializing the FMU state refused: the bytes are JSON but "
                               "not a state of this FMU")
        return decoded

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        """Restore a snapshot of :meth:`_get_fmu_state` (copied: the stored one stays intact).

        The state is checked completely before anything changes; an invalid state raises
        :class:`FmiCallError` (fmi2Error) and leaves the instance as it was (healthy, not
        latched)."""
        if not isinstance(state, dict) or state.get("invalid") or "v" not in state:
            raise FmiCallError("setting the FMU state refused: not a state of this FMU; the "
                               "instance keeps its state")
        backup = self._get_fmu_state()
        try:
            st = json.loads(json.dumps(state))
            phase, failed, start = st["phase"], st["failed"], st["start_time"]
            if phase not in ("instantiated", "initialization", "running", "terminated"):
                raise FmuFailure(f"unknown phase {phase!r}")
            if failed is not None and not isinstance(failed, str):
                raise FmuFailure(f"failed = {failed!r} is neither null nor a message")
            if not (_is_real(start) and math.isfinite(start)):
                raise FmuFailure(f"start_time = {start!r} is not a finite number")
            values = self._state_values(st["v"], phase, failed)
            self.v.update(values)
            self.phase, self.failed, self.start_time = phase, failed, start
            self._grid_last = (None, None)
            self._restore_model_state(st["model"])
        except Exception as exc:  # noqa: BLE001 - roll back to the state before the call
            self.v.update(backup["v"])
            self.phase, self.failed = backup["phase"], backup["failed"]
            self.start_time = backup["start_time"]
            self._grid_last = (None, None)
            try:
                self._restore_model_state(backup["model"])
            except Exception:  # noqa: BLE001
                pass
            raise FmiCallError(f"setting the FMU state refused: {exc}; the instance keeps its "
                               "state") from None

    def _state_values(self, v: Any, phase: str, failed: str | None) -> dict[str, Any]:
        """The variable values of a state to set, checked: every name a variable of this FMU,
        every value of its variable's JSON type, and, in a running or terminated state that has
        not failed, every Real output and parameter finite (a successful initialization and an
        OK step leave them so; before initialization the parameters, and the outputs computed
        from them, are the host's, judged at initialization, as in the native FMUs; inputs are
        the host's, judged by the next step)."""
        if not isinstance(v, dict):
            raise FmuFailure("the state's values are not a table")
        healthy = failed is None and phase in ("running", "terminated")
        values = {}
        for name, value in v.items():
            spec = self.spec_by_name.get(name)
            if spec is None:
                raise FmuFailure(f"state names unknown variable {name!r}")
            if not _json_type_ok(spec.type, value):
                raise FmuFailure(f"{name} = {value!r} is not a {spec.type} value")
            if (healthy and spec.type == "Real" and spec.causality in ("output", "parameter")
                    and not math.isfinite(value)):
                raise FmuFailure(f"{name} = {value!r} is not finite in a state that has not "
                                 "failed")
            values[name] = spec.coerce(value)
        return values

    # ------------------------------------------------------------------ model description
    def to_xml(self, model_options: dict[str, str] | None = None) -> Element:
        """Complete, deterministic modelDescription (no timestamp, GUID from the build)."""
        return self._render(model_options)

    def _render(self, model_options: dict[str, str] | None = None,
                units: dict[str, dict[str, int]] | None = None) -> Element:
        """The modelDescription of this slave's variables (``units``: extra definitions)."""
        opts = dict(self.fmu_options)
        for key, value in (model_options or {}).items():
            opts[key] = value
        return render_model_description(
            self.specs, model_name=self.modelName, guid=str(self.guid),
            description=self.description or self.modelName, author=self.author,
            version=self.version, license=self.license,
            generation_tool=f"build_fmus.py with PythonFMU {self.fmu_build.get('pythonfmu', '')}"
            .strip(),
            cosim_options=opts, log_categories=self.log_categories,
            experiment=self.fmu_experiment, build=self.fmu_build, units=units)

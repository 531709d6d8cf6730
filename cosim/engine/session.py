"""One run of a :class:`cosim.engine.master.Master` in progress: its preparation (parameters,
records, stop conditions, the plan), its initialisation, its stepping in blocks, its result,
its FMU states and the freeing of its instances.

:meth:`Master.run` is one session from start to end; :meth:`Master.start`,
:meth:`Master.advance`, :meth:`Master.save_state`, :meth:`Master.restore_state`,
:meth:`Master.result` and :meth:`Master.finish` drive one step by step. A
:class:`MasterState` holds every component's FMU state (fmi2GetFMUstate / fmi3GetFMUState)
and the master's own: the period reached, the number of rows recorded, the bus of exchanged
values and the failure, if any; restoring it makes the run go on exactly as from the moment
it was saved (the rows recorded after it are overwritten as the run goes on again).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .bounds import check_positive_int, check_record_size, check_steps
from .cloop import compile_c_loop
from .loopgen import STOP_CODE, compile_loop
from .plan import Plan, what_name
from .units import STATUS_NAMES, MasterError, bus_type, convert_value, log_tail, settable

__all__ = ["MasterState", "RunResult", "Session"]


@dataclass
class RunResult:
    """Outcome of :meth:`Master.run`.

    Attributes
    ----------
    data : numpy.ndarray
        Structured array with field ``time`` and one field ``"Comp.var"`` per recorded variable
        (float64 for Real, int32 for Integer, bool for Boolean), like fmpy's results; on failure
        the rows recorded before it.
    status : str
        ``"ok"``, ``"failed"`` or ``"stopped"`` (a ``stop_if`` condition held).
    error : str or None
        Failure message: component, time, FMI status and the FMU's last log lines.
    wall_s : float
        Wall time of the stepping loop (initialisation excluded; see ``init_s``).
    steps : int
        Communication steps completed.
    failure : dict or None
        ``component``, ``time``, ``function``, ``status``, ``log`` of a failure.
    loop : str
        Which per-period loop ran: ``"c"`` (:mod:`cosim.engine.cloop`) or ``"python"``.
    """

    data: np.ndarray
    status: str = "ok"
    error: str | None = None
    wall_s: float = 0.0
    steps: int = 0
    init_s: float = 0.0
    step_size: float = 0.0
    algorithm: str = "gauss-seidel"
    order: tuple[str, ...] = ()
    failure: dict[str, Any] | None = None
    log: dict[str, list[str]] = field(default_factory=dict)
    loop: str = "python"

    @property
    def ok(self) -> bool:
        """True when the run reached its stop time."""
        return self.status == "ok"


def _stop_limit(key: str, limit: Any) -> float:
    """A ``stop_if`` limit: any float > 0 (``inf``: never stops); NaN and the rest refused
    naming the key."""
    if isinstance(limit, bool):
        raise MasterError(f"stop_if {key}: limit must be a number > 0, got {limit!r}")
    try:
        x = float(limit)
    except (TypeError, ValueError):
        raise MasterError(f"stop_if {key}: limit must be a number > 0, got {limit!r}") from None
    if math.isnan(x):
        raise MasterError(f"stop_if {key}: limit is NaN; give a number > 0 (inf: no limit)")
    if not x > 0:
        raise MasterError(f"stop_if {key}: limit must be > 0, got {limit!r}")
    return x


@dataclass
class MasterState:
    """A saved moment of a run (:meth:`Master.save_state`); only its own run restores it.

    Attributes
    ----------
    time : float
        The communication point it was saved at.
    steps : int
        Communication steps completed then.
    """

    time: float
    steps: int
    row: int
    bus: dict[str, np.ndarray]
    fmu_states: dict[str, Any]
    fail: tuple[int, int] | None
    owner: Session = field(repr=False)


class Session:
    """A run being prepared, stepped and ended (module docstring); the arguments are those
    of :meth:`Master.run`. Preparing checks everything that can be checked without the FMUs
    (MasterError naming what is wrong)."""

    def __init__(self, master: Any, stop_time: float | None = None,
                 params: Mapping[str, Any] | None = None, record: Sequence[str] | None = None,
                 decimate: int = 1, start_time: float | None = None,
                 stop_if: Mapping[str, float] | None = None):
        self.m = master
        sysm = master.system
        t0 = sysm.start_time if start_time is None else start_time
        if stop_time is None:
            stop_time = sysm.stop_time
        if stop_time is None:
            raise MasterError("no stop time (give stop_time or a DefaultExperiment)")
        self.h = h = master.step
        try:
            self.n_steps = check_steps(t0, stop_time, h)
            self.decimate = check_positive_int(decimate, "decimate")
        except ValueError as e:
            raise MasterError(str(e)) from None
        self.t0, self.stop_time = float(t0), float(stop_time)
        for n, mult in master.multiples.items():
            if self.n_steps % mult:
                raise MasterError(f"step multiple of {n} ({mult}) does not divide the "
                                  f"{self.n_steps} steps")
        self.settings = self._settings({**sysm.parameters, **(params or {})})
        rec = master._record_list(record)
        self.stops = self._stop_conditions(stop_if or {}, rec)
        self.plan = Plan(master, rec)
        try:
            check_record_size(self.n_steps // self.decimate + 1, sum(self.plan.nbus.values()),
                              self.decimate)
        except ValueError as e:
            raise MasterError(str(e)) from None
        self.units = [master.units[n] for n in master.order]
        self.ok_to_terminate = {u.name: True for u in self.units}
        self.k, self.row, self.sent, self.fail = 0, 1, 0, None
        self.init_s = self.wall_s = 0.0
        self.loop: Any = None
        self.loop_kind = "python"
        self.sink: Any = None
        self.saved: list[MasterState] = []

    def _stop_conditions(self, stop_if: Mapping[str, float],
                         rec: list[tuple[str, Any]]) -> list[tuple[str, str, Any, float]]:
        """(key, component, variable, limit) per condition; its variable added to ``rec``."""
        stops = []
        for key, limit in stop_if.items():
            comp, _, vname = key.partition(".")
            if comp not in self.m.units or not vname:
                raise MasterError(f"stop_if {key!r}: unknown component {comp!r}")
            v = self.m.units[comp].var(vname, f"stop_if {key}")
            if bus_type(v) != "Real" or v.causality != "output":
                raise MasterError(f"stop_if {key}: expected a Real output")
            lim = _stop_limit(key, limit)
            if all(not (c == comp and x is v) for c, x in rec):
                rec.append((comp, v))
            stops.append((key, comp, v, lim))
        return stops

    def _settings(self, values: Mapping[str, Any]) -> dict[str, list[tuple[Any, Any]]]:
        units = self.m.units
        settings: dict[str, list[tuple[Any, Any]]] = {n: [] for n in units}
        for key, value in values.items():
            comp, _, vname = key.partition(".")
            if comp not in units or not vname:
                raise MasterError(f"parameter {key!r}: unknown component {comp!r}")
            v = units[comp].var(vname, f"parameter {key}")
            if not settable(v):
                raise MasterError(f"parameter {key}: cannot be set (causality {v.causality}, "
                                  f"variability {v.variability}, initial {v.initial})")
            settings[comp].append((v, convert_value(units[comp], v, value, key)))
        return settings

    # ---------------------------------------------------------------- initialisation
    def initialize(self, sink: Any = None, progress: Any = None,
                   record_buffers: Any = None) -> None:
        """Instantiate, parametrise and initialise every component, record row 0 and compile
        the loop (MasterError on a failure; the caller frees)."""
        t_init = time.perf_counter()
        plan, units = self.plan, self.units
        for u in units:
            u.log.clear()
            u.instantiate(self.m.logging_on)
        for u in units:
            u.initialize(self.settings[u.name], self.t0, self.stop_time)
        plan.bind()
        plan.initial_exchange()
        for u in units:
            st = u.exit_initialization()
            if st > 1:
                self.ok_to_terminate[u.name] = st < 4
                u.fatal = st >= 4
                raise MasterError(f"component {u.name}: fmi{u.fmi}ExitInitializationMode "
                                  f"returned {STATUS_NAMES[st]}" + log_tail(u.log))
        fail = plan.read_all()
        if fail is not None:
            raise MasterError(plan.describe(fail, self.t0) + " during initialisation")
        nrows = self.n_steps // self.decimate + 1
        if record_buffers is None:
            rec = (np.empty((nrows, plan.nbus["Real"]), dtype=np.float64),
                   np.empty((nrows, plan.nbus["Integer"]), dtype=np.int32),
                   np.empty((nrows, plan.nbus["Boolean"]), dtype=np.int32))
        else:
            rec = record_buffers(nrows, dict(plan.nbus), plan.layout())
        for buf, t in zip(rec, ("Real", "Integer", "Boolean")):
            buf[0] = plan.np_bus[t]
        self.rec = rec
        self.loop, self.loop_kind = self._compile_loop(rec, progress)
        self.sink = sink
        self._send()
        self.init_s = time.perf_counter() - t_init

    def _compile_loop(self, rec: tuple, progress: Any) -> tuple[Any, str]:
        """The per-period loop and its kind: in C where it applies and the master allows it
        (:mod:`.cloop`), else generated Python (:mod:`.loopgen`)."""
        plan, mode = self.plan, self.m.loop
        stops = [(plan.pos[(c, v.name)], lim) for _, c, v, lim in self.stops]
        if mode != "python":
            loop = compile_c_loop(plan, self.t0, self.h, self.decimate, *rec, stops, progress,
                                  STOP_CODE)
            if loop is not None:
                return loop, "c"
            if mode == "c":
                raise MasterError("loop 'c': the C loop does not apply to this system or no C "
                                  "compiler works here (cosim.engine.cloop)")
        return compile_loop(plan, self.t0, self.h, self.decimate, *rec, stops, progress), \
            "python"

    def _send(self) -> None:
        if self.sink is not None and self.row > self.sent:
            r, i, b = self.rec
            s = slice(self.sent, self.row)
            self.sink(self.plan.structured(r[s], i[s], b[s], self.t0, self.h, self.decimate,
                                           self.sent))
            self.sent = self.row

    # ---------------------------------------------------------------- stepping
    def advance(self, k_end: int, show: bool = False) -> None:
        """Step periods up to ``k_end`` (in blocks of about 2000 steps, rows sent to the sink
        after each) or until a failure or a stop condition."""
        wall0 = time.perf_counter()
        bar = None
        chunk = max(self.decimate, (2000 // self.decimate) * self.decimate)
        while self.fail is None and self.k < k_end:
            k1 = min(k_end, self.k + chunk)
            code, k_done, self.row = self.loop(self.k, k1, self.row)
            self._send()
            if code >= 0:
                self.fail, self.k = (code, k_done), k_done
                self._mark_fatal()
                break
            self.k = k1
            if show:
                if bar is None and time.perf_counter() - wall0 > 1.0:
                    from tqdm import tqdm

                    bar = tqdm(total=self.n_steps, initial=self.k, unit="step", leave=False,
                               desc=self.m.system.name, file=sys.stderr)
                elif bar is not None:
                    bar.update(self.k - bar.n)
        if bar is not None:
            bar.close()
        self.wall_s += time.perf_counter() - wall0

    def _mark_fatal(self) -> None:
        """After a Fatal or Error status of a step, its component is not terminated (Fatal:
        nor called again; every unit of the same FMU is marked)."""
        code = self.fail[0]
        if code >= STOP_CODE:
            return
        unit = self.plan.units[code // 100]
        if code % 10 >= 4 and (code // 10) % 10 != 3:
            self.ok_to_terminate[unit.name] = False
            for other in self.m.units.values():
                if other.fmu == unit.fmu or other.unzipdir == unit.unzipdir:
                    other.fatal = True

    # ---------------------------------------------------------------- result
    def result(self) -> RunResult:
        """The rows recorded so far and how the run stands (``ok`` until a failure or a stop
        condition)."""
        plan, (rr, ri, rb) = self.plan, self.rec
        data = plan.structured(rr[:self.row], ri[:self.row], rb[:self.row], self.t0, self.h,
                               self.decimate)
        res = RunResult(data=data, wall_s=self.wall_s, steps=self.k, init_s=self.init_s,
                        step_size=self.h, algorithm=self.m.algorithm, order=self.m.order,
                        loop=self.loop_kind)
        if self.fail is not None and self.fail[0] >= STOP_CODE:
            self._stopped(res)
        elif self.fail is not None:
            self._failed(res)
        return res

    def _stopped(self, res: RunResult) -> None:
        key, comp, v, limit = self.stops[self.fail[0] - STOP_CODE]
        tk = self.t0 + (self.fail[1] + 1) * self.h
        value = float(self.plan.np_bus["Real"][self.plan.pos[(comp, v.name)]])
        res.steps = self.fail[1] + 1
        res.status = "stopped"
        res.error = f"stop condition: |{key}| = {value:.6g} > {limit:g} at t={tk:.9g}"
        res.failure = {"component": comp, "time": tk, "function": "stop_if",
                       "status": "stopped", "variable": key, "value": value, "log": []}

    def _failed(self, res: RunResult) -> None:
        code, kf = self.fail
        comp_i, what, status = code // 100, (code // 10) % 10, code % 10
        plan = self.plan
        unit = plan.units[comp_i]
        tk = self.t0 + kf * self.h
        status_name = ("NaN/inf" if what == 3 else
                       "terminateSimulation" if what == 8 else STATUS_NAMES[status])
        if what == 3:
            bad = plan.nan_names(comp_i)
            msg = (f"component {unit.name}: output {', '.join(bad) or '?'} is not "
                   f"finite after the step from t={tk:.9g}")
        elif what == 8:
            msg = (f"component {unit.name}: fmi3DoStep asked to terminate the "
                   f"simulation (terminateSimulation, status {STATUS_NAMES[status]}) "
                   f"in the step from t={tk:.9g}" + plan.input_sources(comp_i))
        else:
            msg = (f"component {unit.name}: {what_name(unit, what)} returned "
                   f"{status_name} at t={tk:.9g}" + plan.input_sources(comp_i))
        res.status = "failed"
        res.error = msg + log_tail(unit.log)
        res.failure = {"component": unit.name, "time": tk, "function": what_name(unit, what),
                       "status": status_name, "log": list(unit.log)}

    # ---------------------------------------------------------------- FMU states
    @property
    def time(self) -> float:
        """The communication point reached."""
        return self.t0 + self.k * self.h

    def save_state(self) -> MasterState:
        """Every component's FMU state and the master's own (MasterError naming a component
        whose FMU cannot get and set its state, before any state is taken)."""
        for u in self.units:
            if not u.can_save_state:
                raise MasterError(f"component {u.name}: {u.fmu.name} cannot save its state "
                                  "(its modelDescription.xml does not declare "
                                  "canGetAndSetFMUstate=\"true\")")
            if u.fatal:
                raise MasterError(f"component {u.name}: its FMU returned Fatal; its state "
                                  "cannot be saved")
        states: dict[str, Any] = {}
        try:
            for u in self.units:
                states[u.name] = u.get_state()
        except MasterError:
            for name, s in states.items():
                self.m.units[name].free_state(s)
            raise
        saved = MasterState(time=self.time, steps=self.k, row=self.row,
                            bus={t: b.copy() for t, b in self.plan.np_bus.items()},
                            fmu_states=states, fail=self.fail, owner=self)
        self.saved.append(saved)
        return saved

    def restore_state(self, saved: MasterState) -> None:
        """Set every component's FMU state of ``saved`` and the master's own (MasterError when
        ``saved`` is not a state of this run or a component refuses it)."""
        if not isinstance(saved, MasterState) or saved.owner is not self:
            raise MasterError("restore_state: not a state saved by this run of the master "
                              "(states live as long as the run that saved them)")
        for u in self.units:
            if u.fatal:
                raise MasterError(f"component {u.name}: its FMU returned Fatal; no state can "
                                  "be restored")
            u.set_state(saved.fmu_states[u.name])
        for t, b in saved.bus.items():
            np.copyto(self.plan.np_bus[t], b)
        self.k, self.row, self.fail = saved.steps, saved.row, saved.fail
        self.sent = min(self.sent, self.row)

    # ---------------------------------------------------------------- end
    def free(self) -> None:
        """Free the saved FMU states and every instance (best effort)."""
        for saved in self.saved:
            for name, s in saved.fmu_states.items():
                try:
                    self.m.units[name].free_state(s)
                except Exception:  # pragma: no cover - best effort
                    pass
        self.saved.clear()
        for u in self.units:
            try:
                u.free(self.ok_to_terminate.get(u.name, True))
            except Exception:  # pragma: no cover - best effort
                pass


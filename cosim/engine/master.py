"""Fixed-step FMI 2.0 / 3.0 co-simulation master on fmpy's ``FMU2Slave`` and ``FMU3Slave``.

Timing (DESIGN.md, "Discretisation and timing"): communication points t_k = t0 + k h, computed
from the integer k, never accumulated.  Per period k:

* **Gauss-Seidel** (default): for each component in order, set its inputs from the *current*
  values of their sources, ``doStep(t_k, m h)``, read its outputs.  A source stepped earlier
  in the period passes its new outputs on at once (no delay); a source stepped later passes
  the value from the previous period.  For the paper loop the derived order is Controller,
  Arm, Reference: the controller reads x(t_k), x_d(t_k), its output u_k drives the arm over
  [t_k, t_k+1] with no delay.
* **Jacobi**: every component sets its inputs from the values exchanged at t_k, then all step,
  then all outputs are read: every link delays by one period (as libcosim does).

Per-component step multiples m: the component steps only at k % m == 0, with step m h.

The default Gauss-Seidel order is derived from the modelDescription dependencies and
variabilities: the source of a connection steps before its consumer when the connected output
is a sampled-data output (``discrete``, declared without feedthrough: a controller's u, valid
after its step from t_k) or depends on the source's inputs (declared feedthrough, or no
dependencies declared); otherwise (a state output) it steps after the consumer, which then
reads the output at t_k. Contradicting wishes are decided in that order of precedence (a
controller with sampled-data outputs goes before a plant that declares no dependencies).
:meth:`Master.timing_report` lists the order and every connection that carries a delay.
A cycle of feedthrough connections is an algebraic loop and refuses to start
(``allow_algebraic_loops=True`` breaks it at the order).

Recording follows fmpy's convention: row i holds time t_i and the outputs after the step that
ended at t_i (row 0: after initialisation).  A sampled-data controller's output u_k (computed
in its step from t_k) therefore sits in row k+1; :func:`cosim.results.sample_aligned` gives
rows "x(t_k), x_d(t_k), u_k" as the in-process runner writes them.

Components may be FMI 2.0 or FMI 3.0 Co-Simulation FMUs, mixed in one system (FMI 2.0 Real
connects to FMI 3.0 Float64, Integer to Int32, Boolean to Boolean); FMI 3.0 array parameters
and start values take a sequence of their size.

The rooms of the master: :mod:`.units` (loading, logging, values: one component behind one
interface for both FMI versions), :mod:`.order` (the step order and its delays),
:mod:`.plan` (buffers and call lists of one run), :mod:`.loopgen` (the generated loop),
:mod:`.cloop` (the same loop in C, for systems of compiled FMI binaries), :mod:`.session` (one
run in progress: :class:`RunResult`, the FMU states of :meth:`Master.save_state`); this module
holds :class:`Master` and re-exports the public names.

Speed: value-reference and value buffers are ctypes arrays built once; all recorded or
connected outputs of all components live in one contiguous ctypes "bus" (one ``Get`` call
per component, type and period), inputs are set straight from a slice of the bus where the sources
are contiguous (else through one ``numpy.take``), the FMI functions fmpy loaded are called
directly with those arrays, and the per-period loop is generated as straight-line Python for
the system at hand, so no dict lookups, tuple unpacking or object creation happen per step.
Where every component is a compiled FMI binary (no pythonfmu FMU), the loop runs in C instead
(:mod:`.cloop`: the same calls on the same buffers, equal results), one ctypes call per 2000
periods.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .bounds import check_positive_int, check_step, check_steps
from .order import (
    algebraic_loops,
    delayed_connections,
    order_edges,
    order_from_edges,
)
from .plan import Plan
from .session import MasterState, RunResult, Session
from .ssp import System, read_system
from .units import (
    STATUS_NAMES,
    MasterError,
    Unit,
    bus_type,
    extract_fmu,
    load_model_description,
    make_unit,
)

__all__ = [
    "Master",
    "MasterError",
    "MasterState",
    "RunResult",
    "STATUS_NAMES",
    "delayed_connections",
    "extract_fmu",
    "load_model_description",
    "order_edges",
    "order_from_edges",
]


class Master:
    """Fixed-step co-simulation of an SSP system through fmpy's ``FMU2Slave`` / ``FMU3Slave``.

    Parameters
    ----------
    system : System or path-like
        A :class:`cosim.ssp.System` or anything :func:`cosim.ssp.read_system` reads.
    step : float
        Communication step h (> 0).
    algorithm : {"gauss-seidel", "jacobi"}
        Stepping scheme.
    order : sequence of str, optional
        Gauss-Seidel order (all components, each once); derived from the dependencies when
        omitted.
    multiples : mapping of str to int, optional
        Component -> step multiple m (steps every m-th period with step m h).
    allow_algebraic_loops : bool
        Run even when a cycle of direct-feedthrough connections exists (broken by the order).
    logging_on : bool
        ``loggingOn`` at instantiation: the FMUs' log messages go to a per-component buffer of
        the last ``log_lines`` lines (shown in failure messages).
    log_lines : int
        Log lines kept per component.
    loop : {"auto", "c", "python"}
        The per-period loop: ``"auto"`` the C loop where it applies (:mod:`.cloop`), else the
        generated Python loop; ``"c"`` the C loop or MasterError at the run; ``"python"``
        the Python loop.

    Raises
    ------
    MasterError
        Missing FMU, unknown component or variable, bad causality or type in a connection,
        an input driven twice, an algebraic loop, a bad order or step multiple.
    """

    def __init__(
        self,
        system: System | str | os.PathLike,
        step: float = 1e-3,
        algorithm: str = "gauss-seidel",
        order: Sequence[str] | None = None,
        multiples: Mapping[str, int] | None = None,
        allow_algebraic_loops: bool = False,
        logging_on: bool = True,
        log_lines: int = 20,
        loop: str = "auto",
    ):
        if loop not in ("auto", "c", "python"):
            raise MasterError(f"loop {loop!r}: use 'auto', 'c' or 'python'")
        self.loop = loop
        if not isinstance(system, System):
            system = read_system(system)
        self.system = system
        try:
            self.step = check_step(step)
        except ValueError as e:
            raise MasterError(str(e)) from None
        alg = algorithm.lower().replace("_", "-")
        if alg in ("gs", "gaussseidel"):
            alg = "gauss-seidel"
        if alg not in ("gauss-seidel", "jacobi"):
            raise MasterError(f"algorithm {algorithm!r}: use 'gauss-seidel' or 'jacobi'")
        self.algorithm = alg
        self.logging_on = logging_on
        if not system.components:
            raise MasterError(f"system {system.name!r} has no components")
        self.units: dict[str, Unit] = {}
        for name, fmu in system.components.items():
            if not Path(fmu).is_file():
                raise MasterError(f"component {name}: FMU {fmu} not found")
            self.units[name] = make_unit(name, Path(fmu), log_lines)
        self.multiples = {n: 1 for n in self.units}
        for n, m in (multiples or {}).items():
            if n not in self.units:
                raise MasterError(f"step multiple for unknown component {n!r}")
            try:
                self.multiples[n] = check_positive_int(m, f"step multiple of {n}", 10**6)
            except ValueError as e:
                raise MasterError(str(e)) from None
        self._check_connections()
        self.loops = self._algebraic_loops()
        if self.loops and alg == "gauss-seidel" and not allow_algebraic_loops:
            raise MasterError("algebraic loop (direct-feedthrough cycle per the "
                              "modelDescription dependencies): " + " -> ".join(self.loops[0]))
        if order is not None:
            order = [o.strip() for o in order]
            unknown = [o for o in order if o not in self.units]
            if unknown:
                raise MasterError(f"order: unknown component {unknown[0]!r}")
            if sorted(order) != sorted(self.units):
                missing = sorted(set(self.units) - set(order))
                raise MasterError("order must name every component exactly once"
                                  + (f" (missing {', '.join(missing)})" if missing else ""))
            self.order = tuple(order)
        else:
            self.order = self.derive_order()
        self._session: Session | None = None

    # ---------------------------------------------------------------- structure checks
    def _check_connections(self) -> None:
        driven: dict[str, str] = {}
        self._conns = []
        for c in self.system.connections:
            label = f"connection {c.start} -> {c.end}"
            for el in (c.start_element, c.end_element):
                if el not in self.units:
                    raise MasterError(f"{label}: unknown component {el!r}")
            src = self.units[c.start_element].var(c.start_connector, label)
            dst = self.units[c.end_element].var(c.end_connector, label)
            if src.causality != "output":
                raise MasterError(f"{label}: {c.start} is not an output "
                                  f"(causality {src.causality})")
            if dst.causality != "input":
                raise MasterError(f"{label}: {c.end} is not an input (causality {dst.causality})")
            for key, v in ((c.start, src), (c.end, dst)):
                if getattr(v, "dimensions", None):
                    raise MasterError(f"{label}: {key} is an array; connections carry "
                                      "scalar variables")
            st, dt = bus_type(src), bus_type(dst)
            if st is None or dt is None:
                bad = src if st is None else dst
                raise MasterError(f"{label}: {bad.type} connections are not supported "
                                  "(Real/Float64, Integer/Int32, Boolean)")
            if st != dt:
                raise MasterError(f"{label}: type mismatch ({c.start} is {src.type}, "
                                  f"{c.end} is {dst.type})")
            if st != "Real" and (c.factor != 1.0 or c.offset != 0.0):
                raise MasterError(f"{label}: a LinearTransformation needs Real variables")
            declared = self.system.connector_types
            for key, v in ((c.start, src), (c.end, dst)):
                if key in declared and declared[key] != (bus_type(v) or v.type):
                    raise MasterError(f"{label}: connector {key} is declared {declared[key]} "
                                      f"but the FMU variable is {v.type}")
            if c.end in driven:
                raise MasterError(f"{label}: input {c.end} is already driven by {driven[c.end]}")
            driven[c.end] = c.start
            self._conns.append((c, src, dst))

    def _algebraic_loops(self) -> list[list[str]]:
        """Cycles in the graph input -> output (direct feedthrough) -> connected input."""
        return algebraic_loops(self._conns, self.units)

    def derive_order(self) -> tuple[str, ...]:
        """Gauss-Seidel order from the dependencies and variabilities (module docstring):
        :func:`order_edges` ranks the wanted "a before b" edges, :func:`order_from_edges`
        keeps every edge that closes no cycle, by rank, and sorts topologically."""
        edges = order_edges(self._conns, self.units)
        return order_from_edges(list(self.units), edges)

    def delayed_connections(self) -> list[tuple[Any, str]]:
        """Connections whose consumer gets the source's value one period late under this
        algorithm and order: ``(connection, kind)``, ``kind`` ``"sampled"`` (a discrete output
        without feedthrough: a sampled-data controller's u) or ``"feedthrough"``."""
        return delayed_connections(self._conns, self.units, self.order, self.algorithm)

    def timing_report(self) -> list[str]:
        """Lines describing the order and every delayed connection (``cosim run`` prints
        them before stepping); a delayed sampled-data output is marked ``warning:``."""
        lines = [f"order ({self.algorithm}): " + ", ".join(self.order)]
        delayed = self.delayed_connections()
        for c, kind in delayed:
            if kind == "sampled":
                lines.append(f"warning: {c.start} -> {c.end} carries a one-period delay: the "
                             f"sampled-data output {c.start} (discrete, no feedthrough) "
                             f"reaches {c.end_element} late"
                             + (" (Jacobi)" if self.algorithm == "jacobi" else
                                f" ({c.end_element} steps before {c.start_element})"))
            else:
                lines.append(f"delay: {c.start} -> {c.end} (one period, "
                             + ("Jacobi)" if self.algorithm == "jacobi" else
                                f"{c.end_element} steps before {c.start_element})"))
        if not delayed:
            lines.append("delays: none")
        return lines

    # ---------------------------------------------------------------- run
    def _record_list(self, record: Sequence[str] | None) -> list[tuple[str, Any]]:
        out = []
        if record is None:
            for name, unit in self.units.items():
                for v in unit.md.modelVariables:
                    if v.causality == "output" and bus_type(v) is not None:
                        out.append((name, v))
            return out
        for key in record:
            if "." not in key:
                raise MasterError(f"record: {key!r} must be 'Component.variable'")
            comp, vname = key.split(".", 1)
            if comp not in self.units:
                raise MasterError(f"record: unknown component {comp!r}")
            v = self.units[comp].var(vname, "record")
            if bus_type(v) is None:
                kind = "an array" if getattr(v, "dimensions", None) else f"a {v.type}"
                raise MasterError(f"record: {key} is {kind}, not a Real/Float64, "
                                  "Integer/Int32 or Boolean scalar")
            out.append((comp, v))
        return out

    def run(
        self,
        stop_time: float | None = None,
        params: Mapping[str, Any] | None = None,
        record: Sequence[str] | None = None,
        decimate: int = 1,
        quiet: bool = True,
        start_time: float | None = None,
        stop_if: Mapping[str, float] | None = None,
        sink: Any = None,
        progress: Any = None,
        record_buffers: Any = None,
    ) -> RunResult:
        """Run the system once (instantiate, parametrise, initialise, step, free).

        Parameters
        ----------
        stop_time : float, optional
            End time (default: the SSD's DefaultExperiment stopTime). (stop - start) must be a
            whole number of steps (to 1e-9 relative).
        params : mapping, optional
            ``"Comp.var"`` -> value (strings are converted to the variable's type); override
            the system's parameter values.
        record : sequence of str, optional
            Variables to record (default: every output of every component).
        decimate : int
            Record every ``decimate``-th communication point (row 0 always).
        quiet : bool
            No progress bar (otherwise one appears on a terminal after one second of run).
        start_time : float, optional
            Start time (default: the SSD's, else 0).
        stop_if : mapping, optional
            ``"Comp.var"`` (a Real output) -> limit: the run stops after the first step at which
            ``|value| > limit`` (checked every step), with ``status == "stopped"``; the row of
            that step is recorded. Campaigns use it to stop diverging runs.
        sink : callable, optional
            Called with each block of newly recorded rows (a structured array, row 0 first)
            as the run goes on (about every 2000 steps): :mod:`cosim.engine.isolate` streams
            them to the parent process so a crash loses at most one block.
        progress : ctypes array of two int64, optional
            Written at every period: ``[k, i + 1]`` with k the period being computed and i
            the index (in ``order``) of the component being called, so whoever shares the
            memory can name the component and time of a crash or a hang.
        record_buffers : callable, optional
            ``record_buffers(rows, columns, layout) -> (real, integer, boolean)``: the three
            record arrays (float64, int32, int32; ``rows`` x ``columns[type]``) the run writes
            into, one row per recorded step; ``layout`` lists ``(name, type, column)`` of each
            recorded variable. :mod:`cosim.engine.isolate` maps them into memory the parent
            shares, so a crash loses at most the step in progress.

        Returns
        -------
        RunResult
            ``status == "failed"`` when an FMU returned discard/error/fatal or an output
            turned NaN/inf; ``data`` then holds the rows recorded before.

        Raises
        ------
        MasterError
            The run cannot start (bad parameter, failure before stepping, a run of
            :meth:`start` in progress).
        """
        if self._session is not None:
            raise MasterError("a run is already in progress (start()): finish() it first")
        run = Session(self, stop_time, params, record, decimate, start_time, stop_if)
        try:
            run.initialize(sink, progress, record_buffers)
            run.advance(run.n_steps, show=not quiet and sys.stderr.isatty())
            result = run.result()
        finally:
            run.free()
        result.log = {u.name: list(u.log) for u in run.units}
        return result

    # ---------------------------------------------------------------- step by step
    def start(self, stop_time: float | None = None, params: Mapping[str, Any] | None = None,
              record: Sequence[str] | None = None, decimate: int = 1,
              start_time: float | None = None,
              stop_if: Mapping[str, float] | None = None) -> None:
        """Instantiate and initialise the system for a run driven step by step
        (:meth:`advance`, :meth:`save_state`, :meth:`restore_state`, :meth:`result`,
        :meth:`finish`); the arguments are those of :meth:`run`.

        Raises
        ------
        MasterError
            A run is already in progress, or as :meth:`run`.
        """
        if self._session is not None:
            raise MasterError("a run is already in progress (start()): finish() it first")
        run = Session(self, stop_time, params, record, decimate, start_time, stop_if)
        try:
            run.initialize()
        except BaseException:
            run.free()
            raise
        self._session = run

    def _run(self, what: str) -> Session:
        if self._session is None:
            raise MasterError(f"{what}: no run in progress (start() one first)")
        return self._session

    @property
    def time(self) -> float:
        """The communication point the run in progress has reached."""
        return self._run("time").time

    def advance(self, until: float) -> RunResult:
        """Step the run in progress to the communication point ``until`` (at most its stop
        time) or to a failure or stop condition; return :meth:`result`.

        Raises
        ------
        MasterError
            No run in progress, or ``until`` is not a communication point between the time
            reached and the stop time.
        """
        run = self._run("advance")
        try:
            k_end = check_steps(run.t0, until, self.step)
        except ValueError as e:
            raise MasterError(f"advance: {e}") from None
        if not run.k <= k_end <= run.n_steps:
            raise MasterError(f"advance: until = {until!r} must lie between the time reached "
                              f"({run.time:.9g}) and the stop time ({run.stop_time:.9g})")
        run.advance(k_end)
        return run.result()

    def save_state(self) -> MasterState:
        """Save the run in progress: every component's FMU state (fmi2GetFMUstate /
        fmi3GetFMUState) and the master's time, recorded rows and bus of exchanged values.

        Raises
        ------
        MasterError
            No run in progress, or a component's FMU does not declare
            ``canGetAndSetFMUstate`` (named), or it refuses.
        """
        return self._run("save_state").save_state()

    def restore_state(self, saved: MasterState) -> None:
        """Return the run in progress to ``saved`` (of :meth:`save_state` in this run): the
        run then goes on exactly as it did from there.

        Raises
        ------
        MasterError
            No run in progress, ``saved`` is not of this run, or a component refuses it.
        """
        self._run("restore_state").restore_state(saved)

    def result(self) -> RunResult:
        """The result of the run in progress so far (the rows recorded up to :attr:`time`)."""
        return self._run("result").result()

    def finish(self) -> RunResult:
        """End the run in progress: its :meth:`result`, then its states and instances freed."""
        run = self._run("finish")
        self._session = None
        try:
            result = run.result()
        finally:
            run.free()
        result.log = {u.name: list(u.log) for u in run.units}
        return result

    def close(self) -> None:
        """Free any instance left over (runs free their instances themselves; a run in
        progress is ended)."""
        if self._session is not None:
            run, self._session = self._session, None
            run.free()
        for u in self.units.values():
            u.free(False)

    def __enter__(self) -> Master:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


#: The plan class under its former private name (tests and benchmarks of the loop).
_Plan = Plan

"""Fixed-step FMI 2.0 co-simulation master on fmpy's ``FMU2Slave``.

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

Speed: value-reference and value buffers are ctypes arrays built once; all recorded or
connected outputs of all components live in one contiguous ctypes "bus" (one ``fmi2GetReal``
per component and period), inputs are set straight from a slice of the bus where the sources
are contiguous (else through one ``numpy.take``), the FMI functions fmpy loaded are called
directly with those arrays, and the per-period loop is generated as straight-line Python for
the system at hand, so no dict lookups, tuple unpacking or object creation happen per step.
"""

from __future__ import annotations

import atexit
import ctypes
import hashlib
import math
import os
import shutil
import sys
import tempfile
import time
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .safe_archive import ArchiveError, UnsafeXMLError, check_xml_file, safe_extract
from .ssp import System, read_system

__all__ = [
    "Master",
    "MasterError",
    "RunResult",
    "STATUS_NAMES",
    "delayed_connections",
    "extract_fmu",
    "load_model_description",
    "order_edges",
    "order_from_edges",
]

STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
_STOP_CODE = 1_000_000  # loop return codes from here on: a stop_if condition held
_WHAT = ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal", "output", "fmi2SetInteger",
         "fmi2GetInteger", "fmi2SetBoolean", "fmi2GetBoolean")


class MasterError(Exception):
    """A system that cannot be run: the message names the element at fault."""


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

    @property
    def ok(self) -> bool:
        """True when the run reached its stop time."""
        return self.status == "ok"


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


def load_model_description(unzipdir: str | os.PathLike, label: str = "FMU"):
    """Read ``modelDescription.xml`` from an extracted FMU after the DOCTYPE/ENTITY check."""
    from fmpy import read_model_description

    md_path = Path(unzipdir) / "modelDescription.xml"
    if not md_path.is_file():
        raise MasterError(f"{label}: no modelDescription.xml")
    try:
        check_xml_file(md_path)
        return read_model_description(str(md_path))
    except UnsafeXMLError as e:
        raise MasterError(f"{label}: {e}") from None
    except Exception as e:
        raise MasterError(f"{label}: invalid modelDescription.xml: {e}") from None


# --------------------------------------------------------------------------------------------

_CT = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Boolean": ctypes.c_int}
_NP = {"Real": np.float64, "Integer": np.int32, "Boolean": np.int32}
_TYPES = ("Real", "Integer", "Boolean")


class _Unit:
    """One component: its FMU, model description and loaded library."""

    def __init__(self, name: str, fmu: Path, log_lines: int):
        from fmpy.fmi2 import FMU2Slave

        self.name = name
        self.fmu = fmu
        self.unzipdir = extract_fmu(fmu)
        self.md = load_model_description(self.unzipdir, f"component {name} ({fmu.name})")
        if not str(self.md.fmiVersion).startswith("2."):
            raise MasterError(f"component {name}: FMI {self.md.fmiVersion} is not supported "
                              "(FMI 2.0 co-simulation only)")
        if self.md.coSimulation is None:
            raise MasterError(f"component {name}: {fmu.name} has no co-simulation interface")
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.index = {id(v): i for i, v in enumerate(self.md.modelVariables)}
        self.log: deque[str] = deque(maxlen=log_lines)
        try:
            self.slave = FMU2Slave(
                guid=self.md.guid,
                unzipDirectory=str(self.unzipdir),
                modelIdentifier=self.md.coSimulation.modelIdentifier,
                instanceName=name,
            )
        except Exception as e:
            raise MasterError(f"component {name}: cannot load {fmu.name}: {e}") from None
        self.fn = self.slave._functions
        self.callbacks = self._make_callbacks()
        self.instantiated = False
        self.fatal = False

    def _make_callbacks(self):
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        log = self.log

        def logger(env, instance, status, category, message):
            try:
                label = STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status)
                cat = category.decode("utf-8", "replace") if category else ""
                msg = message.decode("utf-8", "replace") if message else ""
                log.append(f"[{label}] {cat}: {msg}".rstrip())
            except Exception:  # never let an exception cross the C boundary
                pass

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._logger_ref = cb.logger
        try:
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(cb))
        except Exception:  # pragma: no cover - the proxy only formats variadic arguments
            pass
        return cb

    def var(self, vname: str, what: str):
        v = self.vars.get(vname)
        if v is None:
            raise MasterError(f"{what}: component {self.name} has no variable {vname!r}")
        return v

    def instantiate(self, logging_on: bool) -> None:
        if self.fatal:
            raise MasterError(f"component {self.name}: its FMU returned fmi2Fatal in an earlier "
                              "run and cannot be used again in this process")
        try:
            self.slave.instantiate(callbacks=self.callbacks, loggingOn=logging_on)
        except Exception as e:
            raise MasterError(f"component {self.name}: fmi2Instantiate failed ({e})"
                              + _log_tail(self.log)) from None
        self.instantiated = True

    def free(self, terminate: bool) -> None:
        if not self.instantiated:
            return
        if self.fatal:
            # FMI 2.0: after fmi2Fatal no function of the FMU may be called (pythonfmu FMUs
            # crash the interpreter later when freed after a fatal exception): leak it
            self.instantiated = False
            return
        c = self.slave.component
        if terminate:
            self.fn["fmi2Terminate"](c)
        self.fn["fmi2FreeInstance"](c)
        self.instantiated = False
        self.slave.component = None


def _log_tail(log: Iterable[str], n: int = 10) -> str:
    lines = list(log)[-n:]
    if not lines:
        return ""
    return "\n  last log lines:\n    " + "\n    ".join(lines)


def _settable(v) -> bool:
    if v.variability == "constant":
        return False
    if v.causality in ("parameter", "input"):
        return True
    return v.initial in ("exact", "approx")


def _convert(v, value: Any, label: str) -> Any:
    t = v.type
    try:
        if t == "Real":
            x = float(value)
            return x
        if t in ("Integer", "Enumeration"):
            if isinstance(value, str):
                f = float(value)
                if f != int(f):
                    raise ValueError(value)
                return int(f)
            if isinstance(value, float) and value != int(value):
                raise ValueError(value)
            return int(value)
        if t == "Boolean":
            if isinstance(value, str):
                s = value.strip().lower()
                if s in ("true", "1", "yes", "on"):
                    return True
                if s in ("false", "0", "no", "off"):
                    return False
                raise ValueError(value)
            return bool(value)
        if t == "String":
            return str(value)
    except (TypeError, ValueError):
        raise MasterError(f"parameter {label}: {value!r} is not a valid {t} value") from None
    raise MasterError(f"parameter {label}: type {t} is not supported")


def _feedthrough(unit: _Unit, out_var) -> set[str] | None:
    """Names of the inputs ``out_var`` depends on directly (None: all, i.e. unknown)."""
    for u in unit.md.outputs:
        if u.variable is out_var:
            if u.dependencies is None:
                return None
            return {d.name for d in u.dependencies if d.causality == "input"}
    return None


def _inputs(unit: _Unit) -> set[str]:
    return {v.name for v in unit.md.modelVariables if v.causality == "input"}


def _output_kind(unit: _Unit, out_var) -> str:
    """How an output reaches a consumer: ``"sampled"`` (discrete, declared without
    feedthrough: computed in doStep from the inputs at t_k, valid after the step),
    ``"feedthrough"`` (declared dependent on inputs), ``"unknown"`` (no dependencies declared
    and the component has inputs: FMI reads that as dependent on all), ``"state"`` (no
    feedthrough: the value at t_k is there before the step)."""
    deps = _feedthrough(unit, out_var)
    if deps is None:
        return "unknown" if _inputs(unit) else "state"
    if deps:
        return "feedthrough"
    return "sampled" if out_var.variability == "discrete" else "state"


#: Order-edge ranks: lower wins when two wanted edges contradict each other.
_EDGE_RANK = {"sampled": 0, "feedthrough": 1, "unknown": 2, "state": 3}


def order_edges(conns, units: Mapping[str, _Unit]) -> list[tuple[int, str, str]]:
    """The "a steps before b" edges each connection wants, as ``(rank, a, b)``.

    A sampled-data output (controller u) wants its source first (else the consumer gets u
    one period late); a feedthrough output, declared or unknown, wants its source first (no
    delay); a state output wants its consumer first (the consumer reads x(t_k)). Sampled-data
    edges rank first: a controller whose outputs are discrete without feedthrough goes before
    a plant that declares no dependencies.
    """
    out = []
    for c, src, _ in conns:
        a, b = c.start_element, c.end_element
        if a == b:
            continue
        kind = _output_kind(units[a], src)
        out.append((_EDGE_RANK[kind], b, a) if kind == "state" else (_EDGE_RANK[kind], a, b))
    return sorted(set(out))


def order_from_edges(names: Sequence[str], edges: Sequence[tuple[int, str, str]]
                     ) -> tuple[str, ...]:
    """Topological order of ``names`` keeping, by rank, every edge that closes no cycle;
    ties in declaration order."""
    rank = {n: i for i, n in enumerate(names)}
    kept: dict[str, set[str]] = {n: set() for n in names}

    def reaches(x: str, y: str) -> bool:
        seen, stack = set(), [x]
        while stack:
            n = stack.pop()
            if n == y:
                return True
            if n not in seen:
                seen.add(n)
                stack.extend(kept[n])
        return False

    for _, a, b in edges:
        if b not in kept[a] and not reaches(b, a):
            kept[a].add(b)
    indeg = {n: 0 for n in names}
    for a in names:
        for b in kept[a]:
            indeg[b] += 1
    ready = sorted((n for n in names if indeg[n] == 0), key=rank.get)
    order: list[str] = []
    while ready:
        n = ready.pop(0)
        order.append(n)
        for b in kept[n]:
            indeg[b] -= 1
            if indeg[b] == 0:
                ready.append(b)
        ready.sort(key=rank.get)
    return tuple(order)


def delayed_connections(conns, units: Mapping[str, _Unit], order: Sequence[str],
                        algorithm: str) -> list[tuple[Any, str]]:
    """Connections that carry a one-period delay: a sampled-data or declared-feedthrough
    output whose consumer steps first (Gauss-Seidel) or any such output under Jacobi.
    ``(connection, kind)`` with kind ``"sampled"`` or ``"feedthrough"``. An output without
    declared dependencies is read at t_k as a state (its sample), not counted as a delay."""
    pos = {n: i for i, n in enumerate(order)}
    out = []
    for c, src, _ in conns:
        kind = _output_kind(units[c.start_element], src)
        if kind in ("state", "unknown"):  # read at t_k: the sample, not a delay
            continue
        late = algorithm == "jacobi" or pos[c.end_element] <= pos[c.start_element]
        if late:
            out.append((c, "sampled" if kind == "sampled" else "feedthrough"))
    return out


class Master:
    """Fixed-step co-simulation of an SSP system through fmpy's ``FMU2Slave``.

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
    ):
        if not isinstance(system, System):
            system = read_system(system)
        self.system = system
        if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
            raise MasterError(f"step {step!r}: must be a positive number")
        self.step = float(step)
        alg = algorithm.lower().replace("_", "-")
        if alg in ("gs", "gaussseidel"):
            alg = "gauss-seidel"
        if alg not in ("gauss-seidel", "jacobi"):
            raise MasterError(f"algorithm {algorithm!r}: use 'gauss-seidel' or 'jacobi'")
        self.algorithm = alg
        self.logging_on = logging_on
        if not system.components:
            raise MasterError(f"system {system.name!r} has no components")
        self.units: dict[str, _Unit] = {}
        for name, fmu in system.components.items():
            if not Path(fmu).is_file():
                raise MasterError(f"component {name}: FMU {fmu} not found")
            self.units[name] = _Unit(name, Path(fmu), log_lines)
        self.multiples = {n: 1 for n in self.units}
        for n, m in (multiples or {}).items():
            if n not in self.units:
                raise MasterError(f"step multiple for unknown component {n!r}")
            if int(m) != m or m < 1:
                raise MasterError(f"step multiple of {n}: {m!r} must be a positive integer")
            self.multiples[n] = int(m)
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
            if src.type != dst.type:
                raise MasterError(f"{label}: type mismatch ({c.start} is {src.type}, "
                                  f"{c.end} is {dst.type})")
            if src.type not in _TYPES:
                raise MasterError(f"{label}: {src.type} connections are not supported")
            if src.type != "Real" and (c.factor != 1.0 or c.offset != 0.0):
                raise MasterError(f"{label}: a LinearTransformation needs Real variables")
            declared = self.system.connector_types
            for key, v in ((c.start, src), (c.end, dst)):
                if key in declared and declared[key] != v.type:
                    raise MasterError(f"{label}: connector {key} is declared {declared[key]} "
                                      f"but the FMU variable is {v.type}")
            if c.end in driven:
                raise MasterError(f"{label}: input {c.end} is already driven by {driven[c.end]}")
            driven[c.end] = c.start
            self._conns.append((c, src, dst))

    def _algebraic_loops(self) -> list[list[str]]:
        """Cycles in the graph input -> output (direct feedthrough) -> connected input."""
        succ: dict[str, list[str]] = {}
        for c, _, _ in self._conns:
            succ.setdefault(c.start, []).append(c.end)
        for name, unit in self.units.items():
            ins = _inputs(unit)
            for u in unit.md.outputs:
                deps = _feedthrough(unit, u.variable)
                for i in (ins if deps is None else deps):
                    succ.setdefault(f"{name}.{i}", []).append(f"{name}.{u.variable.name}")
        color: dict[str, int] = {}
        loops: list[list[str]] = []
        for start in list(succ):
            if color.get(start):
                continue
            stack = [(start, iter(succ.get(start, ())))]
            path = [start]
            color[start] = 1
            while stack:
                node, it = stack[-1]
                nxt = next(it, None)
                if nxt is None:
                    stack.pop()
                    path.pop()
                    color[node] = 2
                    continue
                cstate = color.get(nxt, 0)
                if cstate == 1:
                    loops.append(path[path.index(nxt):] + [nxt])
                elif cstate == 0:
                    color[nxt] = 1
                    path.append(nxt)
                    stack.append((nxt, iter(succ.get(nxt, ()))))
        return loops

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
                    if v.causality == "output" and v.type in _TYPES:
                        out.append((name, v))
            return out
        for key in record:
            if "." not in key:
                raise MasterError(f"record: {key!r} must be 'Component.variable'")
            comp, vname = key.split(".", 1)
            if comp not in self.units:
                raise MasterError(f"record: unknown component {comp!r}")
            v = self.units[comp].var(vname, "record")
            if v.type not in _TYPES:
                raise MasterError(f"record: {key} is a {v.type}, not Real/Integer/Boolean")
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

        Returns
        -------
        RunResult
            ``status == "failed"`` when an FMU returned discard/error/fatal or an output
            turned NaN/inf; ``data`` then holds the rows recorded before.

        Raises
        ------
        MasterError
            The run cannot start (bad parameter, failure before stepping).
        """
        sysm = self.system
        t0 = float(sysm.start_time if start_time is None else start_time)
        if stop_time is None:
            stop_time = sysm.stop_time
        if stop_time is None:
            raise MasterError("no stop time (give stop_time or a DefaultExperiment)")
        h = self.step
        span = float(stop_time) - t0
        n_steps = int(round(span / h))
        if n_steps < 1 or abs(n_steps * h - span) > 1e-9 * max(1.0, abs(span)):
            raise MasterError(f"stop time {stop_time}: not a whole number of steps of {h} "
                              f"from {t0}")
        for n, m in self.multiples.items():
            if n_steps % m:
                raise MasterError(f"step multiple of {n} ({m}) does not divide the "
                                  f"{n_steps} steps")
        decimate = int(decimate)
        if decimate < 1:
            raise MasterError("decimate must be >= 1")
        values: dict[str, Any] = dict(sysm.parameters)
        values.update(params or {})
        settings: dict[str, list[tuple[Any, Any]]] = {n: [] for n in self.units}
        for key, value in values.items():
            comp, _, vname = key.partition(".")
            if comp not in self.units or not vname:
                raise MasterError(f"parameter {key!r}: unknown component {comp!r}")
            v = self.units[comp].var(vname, f"parameter {key}")
            if not _settable(v):
                raise MasterError(f"parameter {key}: cannot be set (causality {v.causality}, "
                                  f"variability {v.variability}, initial {v.initial})")
            settings[comp].append((v, _convert(v, value, key)))
        rec = self._record_list(record)
        stops = []
        for key, limit in (stop_if or {}).items():
            comp, _, vname = key.partition(".")
            if comp not in self.units or not vname:
                raise MasterError(f"stop_if {key!r}: unknown component {comp!r}")
            v = self.units[comp].var(vname, f"stop_if {key}")
            if v.type != "Real" or v.causality != "output":
                raise MasterError(f"stop_if {key}: expected a Real output")
            if not float(limit) > 0:
                raise MasterError(f"stop_if {key}: limit must be > 0, got {limit!r}")
            if all(not (c == comp and x is v) for c, x in rec):
                rec.append((comp, v))
            stops.append((key, comp, v, float(limit)))
        plan = _Plan(self, rec)

        t_init = time.perf_counter()
        units = [self.units[n] for n in self.order]
        ok_to_terminate = {u.name: True for u in units}
        result: RunResult | None = None
        try:
            for u in units:
                u.log.clear()
                u.instantiate(self.logging_on)
            for u in units:
                self._init_one(u, settings[u.name], t0, float(stop_time))
            plan.bind()
            plan.initial_exchange()
            for u in units:
                st = u.fn["fmi2ExitInitializationMode"](u.slave.component)
                if st > 1:
                    ok_to_terminate[u.name] = st < 4
                    u.fatal = st >= 4
                    raise MasterError(f"component {u.name}: fmi2ExitInitializationMode returned "
                                      f"{STATUS_NAMES[st]}" + _log_tail(u.log))
            fail = plan.read_all()
            if fail is not None:
                raise MasterError(plan.describe(fail, t0) + " during initialisation")
            nrows = n_steps // decimate + 1
            rec_r = np.empty((nrows, plan.nbus["Real"]), dtype=np.float64)
            rec_i = np.empty((nrows, plan.nbus["Integer"]), dtype=np.int32)
            rec_b = np.empty((nrows, plan.nbus["Boolean"]), dtype=np.int32)
            rec_r[0] = plan.np_bus["Real"]
            rec_i[0] = plan.np_bus["Integer"]
            rec_b[0] = plan.np_bus["Boolean"]
            loop = plan.compile(t0, h, decimate, rec_r, rec_i, rec_b,
                                [(plan.pos[(c, v.name)], lim) for _, c, v, lim in stops])
            init_s = time.perf_counter() - t_init

            wall0 = time.perf_counter()
            k, row, fail = 0, 1, None
            bar = None
            show = not quiet and sys.stderr.isatty()
            chunk = max(decimate, (2000 // decimate) * decimate)
            while k < n_steps:
                k1 = min(n_steps, k + chunk)
                code, k_done, row = loop(k, k1, row)
                if code >= 0:
                    fail = (code, k_done)
                    k = k_done
                    break
                k = k1
                if show:
                    if bar is None and time.perf_counter() - wall0 > 1.0:
                        from tqdm import tqdm

                        bar = tqdm(total=n_steps, initial=k, unit="step", leave=False,
                                   desc=sysm.name, file=sys.stderr)
                    elif bar is not None:
                        bar.update(k - bar.n)
            wall = time.perf_counter() - wall0
            if bar is not None:
                bar.close()
            data = plan.structured(rec_r[:row], rec_i[:row], rec_b[:row], t0, h, decimate)
            result = RunResult(data=data, wall_s=wall, steps=k, init_s=init_s, step_size=h,
                               algorithm=self.algorithm, order=self.order)
            if fail is not None and fail[0] >= _STOP_CODE:
                key, comp, v, limit = stops[fail[0] - _STOP_CODE]
                tk = t0 + (fail[1] + 1) * h
                value = float(plan.np_bus["Real"][plan.pos[(comp, v.name)]])
                result.steps = fail[1] + 1
                result.status = "stopped"
                result.error = f"stop condition: |{key}| = {value:.6g} > {limit:g} at t={tk:.9g}"
                result.failure = {"component": comp, "time": tk, "function": "stop_if",
                                  "status": "stopped", "variable": key, "value": value,
                                  "log": []}
                fail = None
            if fail is not None:
                code, kf = fail
                comp_i, what, status = code // 100, (code // 10) % 10, code % 10
                unit = plan.units[comp_i]
                tk = t0 + kf * h
                status_name = STATUS_NAMES[status] if what != 3 else "NaN/inf"
                if status >= 4:
                    ok_to_terminate[unit.name] = False
                    for other in self.units.values():
                        if other.fmu == unit.fmu or other.unzipdir == unit.unzipdir:
                            other.fatal = True
                if what == 3:
                    bad = plan.nan_names(comp_i)
                    msg = (f"component {unit.name}: output {', '.join(bad) or '?'} is not "
                           f"finite after the step from t={tk:.9g}")
                else:
                    msg = (f"component {unit.name}: {_WHAT[what]} returned {status_name} at "
                           f"t={tk:.9g}")
                msg += _log_tail(unit.log)
                result.status = "failed"
                result.error = msg
                result.failure = {"component": unit.name, "time": tk, "function": _WHAT[what],
                                  "status": status_name, "log": list(unit.log)}
        finally:
            for u in units:
                try:
                    u.free(ok_to_terminate.get(u.name, True))
                except Exception:  # pragma: no cover - best effort
                    pass
        result.log = {u.name: list(u.log) for u in units}
        return result

    def _init_one(self, u: _Unit, settings: list[tuple[Any, Any]], t0: float,
                  stop: float) -> None:
        from fmpy.fmi1 import FMICallException

        try:
            u.slave.setupExperiment(startTime=t0, stopTime=stop)
            for v, value in settings:
                vr = [v.valueReference]
                if v.type == "Real":
                    u.slave.setReal(vr, [value])
                elif v.type in ("Integer", "Enumeration"):
                    u.slave.setInteger(vr, [value])
                elif v.type == "Boolean":
                    u.slave.setBoolean(vr, [value])
                else:
                    u.slave.setString(vr, [value])
            u.slave.enterInitializationMode()
        except FMICallException as e:
            raise MasterError(f"component {u.name}: {e}" + _log_tail(u.log)) from None

    def close(self) -> None:
        """Free any instance left over (runs free their instances themselves)."""
        for u in self.units.values():
            u.free(False)

    def __enter__(self) -> Master:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _Plan:
    """Buffers and call lists for one run configuration."""

    def __init__(self, master: Master, rec: list[tuple[str, Any]]):
        self.m = master
        self.units = [master.units[n] for n in master.order]
        self.uidx = {u.name: i for i, u in enumerate(self.units)}
        # per component and type: the variables read each step (sources first, then recorded)
        reads: dict[tuple[str, str], list[Any]] = {}
        for c, src, _ in master._conns:
            lst = reads.setdefault((c.start_element, src.type), [])
            if src not in lst:
                lst.append(src)
        self.rec = rec
        for comp, v in rec:
            lst = reads.setdefault((comp, v.type), [])
            if v not in lst:
                lst.append(v)
        # order each component's reads so that a consumer fed by several components finds
        # its sources contiguous across neighbouring regions (no gather per step): variables
        # feeding a consumer whose other sources lie in later regions go last, in earlier
        # regions first, the rest (and record-only variables) in between
        region = {u.name: i for i, u in enumerate(self.units)}
        feeders: dict[str, set[str]] = {}
        for c, _, _ in master._conns:
            feeders.setdefault(c.end_element, set()).add(c.start_element)
        placement: dict[tuple[str, str], tuple[int, int]] = {}
        for c, src, _ in master._conns:
            others = feeders[c.end_element] - {c.start_element}
            me = region[c.start_element]
            if any(region[o] > me for o in others):
                g = 2
            elif any(region[o] < me for o in others):
                g = 0
            else:
                g = 1
            placement.setdefault((c.start_element, src.name), (g, region[c.end_element]))
        for (comp, t), lst in reads.items():
            order = {id(v): i for i, v in enumerate(lst)}
            lst.sort(key=lambda v, comp=comp: (*placement.get((comp, v.name), (1, -1)),
                                               order[id(v)]))
        self.reads = reads
        # bus layout: component regions in order
        self.offset: dict[tuple[str, str], int] = {}
        self.nbus = {}
        self.bus = {}
        self.np_bus = {}
        for t in _TYPES:
            off = 0
            for u in self.units:
                self.offset[(u.name, t)] = off
                off += len(reads.get((u.name, t), ()))
            self.nbus[t] = off
            self.bus[t] = (_CT[t] * max(off, 1))()
            self.np_bus[t] = np.frombuffer(self.bus[t], dtype=_NP[t])[:off]
        self.pos: dict[tuple[str, str], int] = {}
        for (comp, t), lst in reads.items():
            for i, v in enumerate(lst):
                self.pos[(comp, v.name)] = self.offset[(comp, t)] + i

    def _view(self, t: str, off: int, n: int):
        return (_CT[t] * n).from_buffer(self.bus[t], off * ctypes.sizeof(_CT[t]))

    def bind(self) -> None:
        """Build the ctypes arrays for the instances of this run."""
        self.gets: list[list[tuple]] = []   # per unit: (fn, comp, vr, n, buf, type)
        self.sets: list[list[tuple]] = []   # per unit: (fn, comp, vr, n, buf, gather)
        self.nan: list[tuple | None] = []
        for u in self.units:
            comp = u.slave.component
            gl = []
            for t in _TYPES:
                lst = self.reads.get((u.name, t), [])
                if not lst:
                    continue
                vr = (ctypes.c_uint * len(lst))(*[v.valueReference for v in lst])
                buf = self._view(t, self.offset[(u.name, t)], len(lst))
                gl.append((u.fn[f"fmi2Get{t}"], comp, vr, len(lst), buf, t))
            self.gets.append(gl)
            lst = self.reads.get((u.name, "Real"), [])
            if lst:
                off = self.offset[(u.name, "Real")]
                view = self.np_bus["Real"][off:off + len(lst)]
                self.nan.append((view, np.zeros(len(lst))))
            else:
                self.nan.append(None)
            sl = []
            for t in _TYPES:
                pairs = []
                for c, src, dst in self.m._conns:
                    if c.end_element == u.name and dst.type == t:
                        pairs.append((self.pos[(c.start_element, src.name)], dst.valueReference,
                                      c.factor, c.offset))
                if not pairs:
                    continue
                pairs.sort()
                idx = [p[0] for p in pairs]
                vr = (ctypes.c_uint * len(pairs))(*[p[1] for p in pairs])
                n = len(pairs)
                transform = any(p[2] != 1.0 or p[3] != 0.0 for p in pairs)
                contiguous = idx == list(range(idx[0], idx[0] + n))
                if contiguous and not transform:
                    sl.append((u.fn[f"fmi2Set{t}"], comp, vr, n, self._view(t, idx[0], n), None))
                else:
                    buf = (_CT[t] * n)()
                    gnp = np.frombuffer(buf, dtype=_NP[t])
                    gather = (np.asarray(idx, dtype=np.intp), gnp,
                              np.array([p[2] for p in pairs]) if transform else None,
                              np.array([p[3] for p in pairs]) if transform else None)
                    sl.append((u.fn[f"fmi2Set{t}"], comp, vr, n, buf, gather))
            self.sets.append(sl)

    def _apply_sets(self, i: int) -> tuple | None:
        for fn, comp, vr, n, buf, gather in self.sets[i]:
            if gather is not None:
                self._gather(gather, fn)
            st = fn(comp, vr, n, buf)
            if st > 1:
                return (i, 0, st)
        return None

    def _gather(self, gather, fn) -> None:
        idx, gnp, fac, off = gather
        t = "Real" if gnp.dtype == np.float64 else None
        src = self.np_bus["Real"] if t else None
        if src is None:  # Integer/Boolean: find the bus by the setter name
            name = getattr(fn, "__name__", "")
            src = self.np_bus["Boolean" if "Boolean" in name else "Integer"]
        np.take(src, idx, out=gnp)
        if fac is not None:
            gnp *= fac
            gnp += off

    def _read(self, i: int) -> tuple | None:
        for fn, comp, vr, n, buf, t in self.gets[i]:
            st = fn(comp, vr, n, buf)
            if st > 1:
                return (i, 2 if t == "Real" else (5 if t == "Integer" else 7), st)
        return None

    def initial_exchange(self) -> None:
        """In initialisation mode: read every output, then set each component's inputs in
        order (re-reading its outputs after), so start values flow along connections."""
        for i in range(len(self.units)):
            fail = self._read(i)
            if fail is not None:
                raise MasterError(self.describe(fail, None) + " during initialisation")
        for i in range(len(self.units)):
            fail = self._apply_sets(i) or self._read(i)
            if fail is not None:
                raise MasterError(self.describe(fail, None) + " during initialisation")

    def read_all(self) -> tuple | None:
        for i in range(len(self.units)):
            fail = self._read(i)
            if fail is not None:
                return fail
            if self.nan[i] is not None:
                view, z = self.nan[i]
                if z.dot(view) != 0.0:
                    return (i, 3, 0)
        return None

    def describe(self, fail: tuple, t: float | None) -> str:
        i, what, st = fail
        u = self.units[i]
        where = f" at t={t:.9g}" if t is not None else ""
        if what == 3:
            return (f"component {u.name}: output {', '.join(self.nan_names(i))} is not finite"
                    f"{where}" + _log_tail(u.log))
        return f"component {u.name}: {_WHAT[what]} returned {STATUS_NAMES[st]}{where}" + \
            _log_tail(u.log)

    def nan_names(self, i: int) -> list[str]:
        u = self.units[i]
        lst = self.reads.get((u.name, "Real"), [])
        off = self.offset[(u.name, "Real")]
        vals = self.np_bus["Real"][off:off + len(lst)]
        return [f"{u.name}.{v.name}" for v, x in zip(lst, vals) if not math.isfinite(x)]

    # ---------------------------------------------------------------- code generation
    def compile(self, t0: float, h: float, decimate: int, rec_r, rec_i, rec_b,
                stops: Sequence[tuple[int, float]] = ()):
        """Generate the per-period loop as straight-line Python for this system.

        The generated function ``loop(k0, k1, row)`` steps periods k0..k1-1 and returns
        ``(code, k, row)``: code -1 when all went well, else ``(unit*10 + what)*10 + status``
        (what: 0 set, 1 doStep, 2 get, 3 NaN, 4..7 Integer/Boolean set/get) with k the period
        that failed, or ``_STOP_CODE + j`` when stop condition j (bus position, limit) held
        after period k; row is the next free row of the record.
        """
        ns: dict[str, Any] = {"rec_r": rec_r, "rec_i": rec_i, "rec_b": rec_b,
                              "bus_r": self.np_bus["Real"], "bus_i": self.np_bus["Integer"],
                              "bus_b": self.np_bus["Boolean"], "take": np.take,
                              "multiply": np.multiply, "add": np.add,
                              "h": h, "t0": t0}
        lines: list[str] = []
        m = self.m
        jacobi = m.algorithm == "jacobi"

        def fail(i: int, what: int, ind: str) -> str:
            return f"{ind}if s > 1: return ({i} * 10 + {what}) * 10 + s, k, row"

        set_blocks: dict[int, list[str]] = {}
        step_blocks: dict[int, list[str]] = {}
        get_blocks: dict[int, list[str]] = {}
        for i, u in enumerate(self.units):
            mult = m.multiples[u.name]
            ns[f"c{i}"] = u.slave.component
            ns[f"step{i}"] = u.fn["fmi2DoStep"]
            ns[f"hs{i}"] = mult * h
            sb: list[str] = []
            for j, (fn, comp, vr, n, buf, gather) in enumerate(self.sets[i]):
                key = f"{i}_{j}"
                ns[f"sf{key}"], ns[f"svr{key}"], ns[f"sn{key}"], ns[f"sb{key}"] = fn, vr, n, buf
                name = getattr(fn, "__name__", "fmi2SetReal")
                what = 0 if "Real" in name else (4 if "Integer" in name else 6)
                if gather is not None:
                    idx, gnp, fac, off = gather
                    bus = "bus_r" if "Real" in name else ("bus_i" if "Integer" in name
                                                          else "bus_b")
                    ns[f"gi{key}"], ns[f"gn{key}"] = idx, gnp
                    sb.append(f"take({bus}, gi{key}, out=gn{key})")
                    if fac is not None:
                        ns[f"gf{key}"], ns[f"go{key}"] = fac, off
                        sb.append(f"multiply(gn{key}, gf{key}, out=gn{key})")
                        sb.append(f"add(gn{key}, go{key}, out=gn{key})")
                sb.append(f"s = sf{key}(c{i}, svr{key}, sn{key}, sb{key})")
                sb.append(fail(i, what, ""))
            set_blocks[i] = sb
            step_blocks[i] = [f"s = step{i}(c{i}, t, hs{i}, 1)", fail(i, 1, "")]
            gb: list[str] = []
            for j, (fn, comp, vr, n, buf, t) in enumerate(self.gets[i]):
                key = f"{i}_{j}"
                ns[f"gf{key}_"], ns[f"gvr{key}"], ns[f"gn{key}_"], ns[f"gb{key}"] = \
                    fn, vr, n, buf
                what = 2 if t == "Real" else (5 if t == "Integer" else 7)
                gb.append(f"s = gf{key}_(c{i}, gvr{key}, gn{key}_, gb{key})")
                gb.append(fail(i, what, ""))
            if self.nan[i] is not None:
                ns[f"nv{i}"], ns[f"nz{i}"] = self.nan[i]
                gb.append(f"if nz{i}.dot(nv{i}) != 0.0: return ({i} * 10 + 3) * 10, k, row")
            get_blocks[i] = gb

        body: list[str] = []

        def guarded(i: int, block: list[str]) -> list[str]:
            mult = m.multiples[self.units[i].name]
            if mult == 1 or not block:
                return block
            return [f"if k % {mult} == 0:"] + ["    " + b for b in block]

        n_units = len(self.units)
        if jacobi:
            for i in range(n_units):
                body += guarded(i, set_blocks[i])
            for i in range(n_units):
                body += guarded(i, step_blocks[i])
            for i in range(n_units):
                body += guarded(i, get_blocks[i])
        else:
            for i in range(n_units):
                body += guarded(i, set_blocks[i] + step_blocks[i] + get_blocks[i])
        store = []
        if self.nbus["Real"]:
            store.append("rec_r[row] = bus_r")
        if self.nbus["Integer"]:
            store.append("rec_i[row] = bus_i")
        if self.nbus["Boolean"]:
            store.append("rec_b[row] = bus_b")
        store.append("row += 1")
        if decimate == 1:
            body += store
        else:
            body.append(f"if (k + 1) % {decimate} == 0:")
            body += ["    " + s for s in store]
        for j, (pos, limit) in enumerate(stops):
            body.append(f"if abs(bus_r[{pos}]) > {limit!r}: return {_STOP_CODE + j}, k, row")

        names = sorted(ns)
        lines.append("def _make(" + ", ".join(names) + "):")
        lines.append("    def loop(k0, k1, row):")
        lines.append("        for k in range(k0, k1):")
        lines.append("            t = k * h" if t0 == 0.0 else "            t = t0 + k * h")
        lines += ["            " + b for b in body]
        lines.append("        return -1, k1, row")
        lines.append("    return loop")
        src = "\n".join(lines)
        scope: dict[str, Any] = {}
        exec(compile(src, f"<cosim loop {m.system.name}>", "exec"), scope)  # noqa: S102
        self.source = src
        return scope["_make"](**ns)

    def structured(self, rr, ri, rb, t0: float, h: float, decimate: int) -> np.ndarray:
        n = rr.shape[0]
        dtype = [("time", np.float64)]
        cols = []
        seen = set()
        for comp, v in self.rec:
            key = f"{comp}.{v.name}"
            if key in seen:
                continue
            seen.add(key)
            j = self.pos[(comp, v.name)]
            if v.type == "Real":
                dtype.append((key, np.float64))
                cols.append((key, rr, j))
            elif v.type == "Integer":
                dtype.append((key, np.int32))
                cols.append((key, ri, j))
            else:
                dtype.append((key, np.bool_))
                cols.append((key, rb, j))
        out = np.empty(n, dtype=dtype)
        out["time"] = t0 + np.arange(n, dtype=np.float64) * decimate * h
        for key, arr, j in cols:
            out[key] = arr[:, j] != 0 if arr is rb else arr[:, j]
        return out

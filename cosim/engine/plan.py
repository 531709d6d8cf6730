"""The buffers and call lists of one run configuration (:class:`Plan`).

All recorded or connected outputs of all components live in one contiguous ctypes "bus" per
type (Real, Integer, Boolean; one ``Get`` call per component, type and period); inputs are set
straight from a slice of the bus where the sources are contiguous, else through one
``numpy.take`` into a buffer of their own (also where a linear transformation applies, or
where the destination's C type differs: an FMI 3.0 Boolean is a C ``bool``, the Boolean bus
holds FMI 2.0's ``int``). The calls are FMI 2.0 or 3.0 by component; :mod:`.loopgen` turns the
lists into the per-period loop.

Failures are reported as tuples ``(unit index, what, status)`` with ``what`` one of
:data:`WHAT`'s indices.
"""

from __future__ import annotations

import ctypes
import math
from typing import Any

import numpy as np

from .units import BUS_NP, BUS_TYPES, STATUS_NAMES, MasterError, Unit, bus_type, log_tail

__all__ = ["Plan", "WHAT", "what_name", "CT"]

_CT2 = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Boolean": ctypes.c_int}
_CT3 = {"Real": ctypes.c_double, "Integer": ctypes.c_int32, "Boolean": ctypes.c_bool}
#: the bus's C types (FMI 2.0's)
CT = _CT2
#: what failed, by code: (FMI call or check, bus type)
WHAT = (("Set", "Real"), ("DoStep", ""), ("Get", "Real"), ("output", ""),
        ("Set", "Integer"), ("Get", "Integer"), ("Set", "Boolean"), ("Get", "Boolean"),
        ("terminate", ""))
_GET_CODE = {"Real": 2, "Integer": 5, "Boolean": 7}
_SET_CODE = {"Real": 0, "Integer": 4, "Boolean": 6}


def what_name(unit: Unit, what: int) -> str:
    """The FMI function (or check) of failure code ``what`` for ``unit``."""
    kind, t = WHAT[what]
    if kind == "output":
        return "output"
    if kind == "terminate":
        return "fmi3DoStep (terminateSimulation)"
    return unit.function_name(kind, t or "Real")


class Plan:
    """Buffers and call lists for one run configuration (see the module docstring).

    Parameters
    ----------
    master : Master
        Gives the units (in step order), the connections and the algorithm.
    rec : list of (component, variable)
        The variables to record.
    """

    def __init__(self, master: Any, rec: list[tuple[str, Any]]):
        self.m = master
        self.units: list[Unit] = [master.units[n] for n in master.order]
        self.uidx = {u.name: i for i, u in enumerate(self.units)}
        # per component and bus type: the variables read each step (sources, then recorded)
        reads: dict[tuple[str, str], list[Any]] = {}
        for c, src, _ in master._conns:
            lst = reads.setdefault((c.start_element, bus_type(src)), [])
            if src not in lst:
                lst.append(src)
        self.rec = rec
        for comp, v in rec:
            lst = reads.setdefault((comp, bus_type(v)), [])
            if v not in lst:
                lst.append(v)
        self._place(reads)
        self.reads = reads
        # bus layout: component regions in order
        self.offset: dict[tuple[str, str], int] = {}
        self.nbus: dict[str, int] = {}
        self.bus: dict[str, Any] = {}
        self.np_bus: dict[str, np.ndarray] = {}
        for t in BUS_TYPES:
            off = 0
            for u in self.units:
                self.offset[(u.name, t)] = off
                off += len(reads.get((u.name, t), ()))
            self.nbus[t] = off
            self.bus[t] = (CT[t] * max(off, 1))()
            self.np_bus[t] = np.frombuffer(self.bus[t], dtype=BUS_NP[t])[:off]
        self.pos: dict[tuple[str, str], int] = {}
        for (comp, t), lst in reads.items():
            for i, v in enumerate(lst):
                self.pos[(comp, v.name)] = self.offset[(comp, t)] + i

    def _place(self, reads: dict[tuple[str, str], list[Any]]) -> None:
        """Order each component's reads so that a consumer fed by several components finds
        its sources contiguous across neighbouring regions (no gather per step): variables
        feeding a consumer whose other sources lie in later regions go last, in earlier
        regions first, the rest (and record-only variables) in between."""
        m = self.m
        region = {u.name: i for i, u in enumerate(self.units)}
        feeders: dict[str, set[str]] = {}
        for c, _, _ in m._conns:
            feeders.setdefault(c.end_element, set()).add(c.start_element)
        placement: dict[tuple[str, str], tuple[int, int]] = {}
        for c, src, _ in m._conns:
            others = feeders[c.end_element] - {c.start_element}
            me = region[c.start_element]
            if any(region[o] > me for o in others):
                g = 2
            elif any(region[o] < me for o in others):
                g = 0
            else:
                g = 1
            placement.setdefault((c.start_element, src.name), (g, region[c.end_element]))
        for (comp, _t), lst in reads.items():
            order = {id(v): i for i, v in enumerate(lst)}
            lst.sort(key=lambda v, comp=comp: (*placement.get((comp, v.name), (1, -1)),
                                               order[id(v)]))

    def _view(self, t: str, off: int, n: int):
        return (CT[t] * n).from_buffer(self.bus[t], off * ctypes.sizeof(CT[t]))

    # ---------------------------------------------------------------- binding
    def bind(self) -> None:
        """Build the ctypes arrays for the instances of this run.

        ``gets[i]``: ``(fn, comp, vr, n, buf, type, fmi3, copy)``, ``copy`` None or
        ``(bus slice, buffer view)`` to copy after the call; ``sets[i]``:
        ``(fn, comp, vr, n, buf, gather, fmi3, type)``, ``gather`` None or
        ``(bus indices, buffer view, factors, offsets)``.
        """
        self.gets: list[list[tuple]] = []
        self.sets: list[list[tuple]] = []
        self.nan: list[tuple | None] = []
        for u in self.units:
            self.gets.append(self._bind_gets(u))
            lst = self.reads.get((u.name, "Real"), [])
            if lst:
                off = self.offset[(u.name, "Real")]
                view = self.np_bus["Real"][off:off + len(lst)]
                self.nan.append((view, np.zeros(len(lst))))
            else:
                self.nan.append(None)
            self.sets.append(self._bind_sets(u))

    def _bind_gets(self, u: Unit) -> list[tuple]:
        comp = u.component
        fmi3 = u.fmi == 3
        out = []
        for t in BUS_TYPES:
            lst = self.reads.get((u.name, t), [])
            if not lst:
                continue
            n = len(lst)
            vr = (ctypes.c_uint * n)(*[v.valueReference for v in lst])
            off = self.offset[(u.name, t)]
            fn = u.fn[u.function_name("Get", t)]
            if fmi3 and _CT3[t] is not CT[t]:
                buf = (_CT3[t] * n)()
                copy = (self.np_bus[t][off:off + n], np.frombuffer(buf, dtype=np.bool_))
            else:
                buf, copy = self._view(t, off, n), None
            out.append((fn, comp, vr, n, buf, t, fmi3, copy))
        return out

    def _bind_sets(self, u: Unit) -> list[tuple]:
        comp = u.component
        fmi3 = u.fmi == 3
        out = []
        for t in BUS_TYPES:
            pairs = []
            for c, src, dst in self.m._conns:
                if c.end_element == u.name and bus_type(dst) == t:
                    pairs.append((self.pos[(c.start_element, src.name)], dst.valueReference,
                                  c.factor, c.offset))
            if not pairs:
                continue
            pairs.sort()
            idx = [p[0] for p in pairs]
            n = len(pairs)
            vr = (ctypes.c_uint * n)(*[p[1] for p in pairs])
            transform = any(p[2] != 1.0 or p[3] != 0.0 for p in pairs)
            contiguous = idx == list(range(idx[0], idx[0] + n))
            ctype = _CT3[t] if fmi3 else CT[t]
            fn = u.fn[u.function_name("Set", t)]
            if contiguous and not transform and ctype is CT[t]:
                out.append((fn, comp, vr, n, self._view(t, idx[0], n), None, fmi3, t))
                continue
            buf = (ctype * n)()
            gnp = np.frombuffer(buf, dtype=np.bool_ if ctype is ctypes.c_bool else BUS_NP[t])
            gather = (np.asarray(idx, dtype=np.intp), gnp,
                      np.array([p[2] for p in pairs]) if transform else None,
                      np.array([p[3] for p in pairs]) if transform else None)
            out.append((fn, comp, vr, n, buf, gather, fmi3, t))
        return out

    # ---------------------------------------------------------------- calls outside the loop
    def _apply_sets(self, i: int) -> tuple | None:
        for fn, comp, vr, n, buf, gather, fmi3, t in self.sets[i]:
            if gather is not None:
                idx, gnp, fac, off = gather
                if gnp.dtype == np.bool_:
                    gnp[:] = self.np_bus[t][idx] != 0
                else:
                    np.take(self.np_bus[t], idx, out=gnp)
                if fac is not None:
                    gnp *= fac
                    gnp += off
            st = fn(comp, vr, n, buf, n) if fmi3 else fn(comp, vr, n, buf)
            if st > 1:
                return (i, _SET_CODE[t], st)
        return None

    def _read(self, i: int) -> tuple | None:
        for fn, comp, vr, n, buf, t, fmi3, copy in self.gets[i]:
            st = fn(comp, vr, n, buf, n) if fmi3 else fn(comp, vr, n, buf)
            if st > 1:
                return (i, _GET_CODE[t], st)
            if copy is not None:
                copy[0][:] = copy[1]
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
        """Read every component's outputs; the first failure (or non-finite output)."""
        for i in range(len(self.units)):
            fail = self._read(i)
            if fail is not None:
                return fail
            if self.nan[i] is not None:
                view, z = self.nan[i]
                with np.errstate(invalid="ignore"):
                    if z.dot(view) != 0.0:
                        return (i, 3, 0)
        return None

    # ---------------------------------------------------------------- reports
    def describe(self, fail: tuple, t: float | None) -> str:
        """A failure ``(unit, what, status)`` as one message naming the component."""
        i, what, st = fail
        u = self.units[i]
        where = f" at t={t:.9g}" if t is not None else ""
        if what == 3:
            return (f"component {u.name}: output {', '.join(self.nan_names(i))} is not finite"
                    f"{where}" + log_tail(u.log))
        return (f"component {u.name}: {what_name(u, what)} returned {STATUS_NAMES[st]}{where}"
                + self.input_sources(i) + log_tail(u.log))

    def nan_names(self, i: int) -> list[str]:
        """The recorded or connected outputs of unit ``i`` that are not finite now."""
        u = self.units[i]
        lst = self.reads.get((u.name, "Real"), [])
        off = self.offset[(u.name, "Real")]
        vals = self.np_bus["Real"][off:off + len(lst)]
        return [f"{u.name}.{v.name}" for v, x in zip(lst, vals) if not math.isfinite(x)]

    def input_sources(self, i: int, threshold: float = 1e15) -> str:
        """Where the bad inputs of unit ``i`` came from: every Real input whose value is out
        of its declared range or above ``threshold`` in magnitude (finite: a non-finite
        output fails at its source already), with the component that produced it and that
        component's last log lines, so that a consumer's failure names the origin of the
        value; "" when no input is suspect."""
        u = self.units[i]
        bad, sources = [], []
        for c, src, dst in self.m._conns:
            if c.end_element != u.name or bus_type(src) != "Real":
                continue
            x = float(self.np_bus["Real"][self.pos[(c.start_element, src.name)]])
            x = x * c.factor + c.offset
            lo, hi = _limits(dst)
            if abs(x) > threshold or (lo is not None and x < lo) or (hi is not None and x > hi):
                bad.append(f"{c.end} = {x:.6g} from component {c.start_element} ({c.start})")
                if c.start_element not in sources:
                    sources.append(c.start_element)
        if not bad:
            return ""
        text = "; suspect input(s) produced by another component: " + ", ".join(bad)
        for name in sources:
            tail = log_tail(self.m.units[name].log, 3)
            if tail:
                text += tail.replace("last log lines", f"last log lines of {name}", 1)
        return text

    def layout(self) -> list[tuple[str, str, int]]:
        """``(name, type, column)`` of each recorded variable, once each, in record order
        (``type`` is the bus: ``Real``, ``Integer`` or ``Boolean``)."""
        out, seen = [], set()
        for comp, v in self.rec:
            key = f"{comp}.{v.name}"
            if key not in seen:
                seen.add(key)
                out.append((key, bus_type(v), self.pos[(comp, v.name)]))
        return out

    def structured(self, rr, ri, rb, t0: float, h: float, decimate: int,
                   row0: int = 0) -> np.ndarray:
        """Rows of the record as a structured array (fmpy's layout: ``time`` first)."""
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
            t = bus_type(v)
            if t == "Real":
                dtype.append((key, np.float64))
                cols.append((key, rr, j))
            elif t == "Integer":
                dtype.append((key, np.int32))
                cols.append((key, ri, j))
            else:
                dtype.append((key, np.bool_))
                cols.append((key, rb, j))
        out = np.empty(n, dtype=dtype)
        out["time"] = t0 + np.arange(row0, row0 + n, dtype=np.float64) * decimate * h
        for key, arr, j in cols:
            out[key] = arr[:, j] != 0 if arr is rb else arr[:, j]
        return out


def _limits(v: Any) -> tuple[float | None, float | None]:
    out = []
    for attr in ("min", "max"):
        x = getattr(v, attr, None)
        if x in (None, "") and getattr(v, "declaredType", None) is not None:
            x = getattr(v.declaredType, attr, None)
        try:
            out.append(None if x in (None, "") else float(x))
        except (TypeError, ValueError):
            out.append(None)
    return out[0], out[1]

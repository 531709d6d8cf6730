"""The per-period loop of a run, generated as straight-line Python for the system at hand.

:func:`compile_loop` turns a bound :class:`cosim.engine.plan.Plan` into a function
``loop(k0, k1, row)`` that steps periods k0..k1-1 with the FMI functions fmpy loaded, called
directly on the plan's ctypes arrays: no dict lookups, tuple unpacking or object creation per
step. Every value the loop needs (buffers, functions, step sizes, stop limits) enters the
generated code as a name bound in its closure, never as text, so any float works (``inf``
limits included) and the source holds nothing but names and small integers.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .plan import Plan

__all__ = ["STOP_CODE", "compile_loop"]

STOP_CODE = 1_000_000  # loop return codes from here on: a stop_if condition held
_BUS = {"Real": "bus_r", "Integer": "bus_i", "Boolean": "bus_b"}
_SET_CODE = {"Real": 0, "Integer": 4, "Boolean": 6}
_GET_CODE = {"Real": 2, "Integer": 5, "Boolean": 7}


def _fail(i: int, what: int) -> str:
    return f"if s > 1: return ({i} * 10 + {what}) * 10 + s, k, row"


def _set_block(plan: Plan, i: int, ns: dict[str, Any]) -> list[str]:
    sb: list[str] = []
    for j, (fn, _comp, vr, n, buf, gather, fmi3, t) in enumerate(plan.sets[i]):
        key = f"{i}_{j}"
        ns[f"sf{key}"], ns[f"svr{key}"], ns[f"sn{key}"], ns[f"sb{key}"] = fn, vr, n, buf
        if gather is not None:
            idx, gnp, fac, off = gather
            ns[f"gi{key}"], ns[f"gn{key}"] = idx, gnp
            if gnp.dtype == np.bool_:
                sb.append(f"gn{key}[:] = {_BUS[t]}[gi{key}]")
            else:
                sb.append(f"take({_BUS[t]}, gi{key}, out=gn{key})")
            if fac is not None:
                ns[f"gf{key}"], ns[f"go{key}"] = fac, off
                sb.append(f"multiply(gn{key}, gf{key}, out=gn{key})")
                sb.append(f"add(gn{key}, go{key}, out=gn{key})")
        extra = f", sn{key}" if fmi3 else ""
        sb.append(f"s = sf{key}(c{i}, svr{key}, sn{key}, sb{key}{extra})")
        sb.append(_fail(i, _SET_CODE[t]))
    return sb


def _step_block(plan: Plan, i: int, ns: dict[str, Any]) -> list[str]:
    u = plan.units[i]
    ns[f"step{i}"] = u.fn[u.function_name("DoStep")]
    ns[f"hs{i}"] = plan.m.multiples[u.name] * plan.h
    if u.fmi == 2:
        return [f"s = step{i}(c{i}, t, hs{i}, 1)", _fail(i, 1)]
    # FMI 3.0: noSetFMUStatePriorToCurrentPoint, then the out-flags by reference; an FMU
    # that asks to terminate ends the run as a failure of that component
    ns[f"ev{i}"], ns[f"te{i}"], ns[f"er{i}"], ns[f"ls{i}"] = u.step_refs
    ns[f"tf{i}"] = u.step_flags[1]
    return [f"s = step{i}(c{i}, t, hs{i}, True, ev{i}, te{i}, er{i}, ls{i})", _fail(i, 1),
            f"if tf{i}.value: return ({i} * 10 + 8) * 10 + s, k, row"]


def _get_block(plan: Plan, i: int, ns: dict[str, Any]) -> list[str]:
    gb: list[str] = []
    for j, (fn, _comp, vr, n, buf, t, fmi3, copy) in enumerate(plan.gets[i]):
        key = f"{i}_{j}"
        ns[f"gf{key}_"], ns[f"gvr{key}"], ns[f"gn{key}_"], ns[f"gb{key}"] = fn, vr, n, buf
        extra = f", gn{key}_" if fmi3 else ""
        gb.append(f"s = gf{key}_(c{i}, gvr{key}, gn{key}_, gb{key}{extra})")
        gb.append(_fail(i, _GET_CODE[t]))
        if copy is not None:
            ns[f"cd{key}"], ns[f"cs{key}"] = copy
            gb.append(f"cd{key}[:] = cs{key}")
    if plan.nan[i] is not None:
        ns[f"nv{i}"], ns[f"nz{i}"] = plan.nan[i]
        gb.append(f"if nz{i}.dot(nv{i}) != 0.0: return ({i} * 10 + 3) * 10, k, row")
    return gb


def compile_loop(plan: Plan, t0: float, h: float, decimate: int, rec_r, rec_i, rec_b,
                 stops: Sequence[tuple[int, float]] = (), progress: Any = None):
    """Generate the per-period loop (module docstring) for a bound plan.

    The generated function ``loop(k0, k1, row)`` returns ``(code, k, row)``: code -1 when all
    went well, else ``(unit*10 + what)*10 + status`` (``what`` indexes
    :data:`cosim.engine.plan.WHAT`) with k the period that failed, or ``STOP_CODE + j`` when
    stop condition j (bus position, limit) held after period k; row is the next free row.

    Parameters
    ----------
    stops : sequence of (int, float)
        Real bus position and limit (> 0, ``inf`` allowed: never holds) per stop condition.
    """
    m = plan.m
    plan.h = h
    ns: dict[str, Any] = {"rec_r": rec_r, "rec_i": rec_i, "rec_b": rec_b,
                          "bus_r": plan.np_bus["Real"], "bus_i": plan.np_bus["Integer"],
                          "bus_b": plan.np_bus["Boolean"], "take": np.take,
                          "multiply": np.multiply, "add": np.add, "h": h, "t0": t0}
    n_units = len(plan.units)
    blocks = []
    for i, u in enumerate(plan.units):
        ns[f"c{i}"] = u.component
        blocks.append((_set_block(plan, i, ns), _step_block(plan, i, ns),
                       _get_block(plan, i, ns)))
    body: list[str] = []
    if progress is not None:  # where a crash or a hang happens: [k, unit + 1]
        ns["prog"] = progress
        body.append("prog[0] = k")
        for i in range(n_units):
            for b in blocks[i]:
                if b:
                    b.insert(0, f"prog[1] = {i + 1}")

    def guarded(i: int, block: list[str]) -> list[str]:
        mult = m.multiples[plan.units[i].name]
        if mult == 1 or not block:
            return block
        return [f"if k % {mult} == 0:"] + ["    " + b for b in block]

    if m.algorithm == "jacobi":
        for part in range(3):
            for i in range(n_units):
                body += guarded(i, blocks[i][part])
    else:
        for i in range(n_units):
            body += guarded(i, blocks[i][0] + blocks[i][1] + blocks[i][2])
    store = [f"rec_{x}[row] = bus_{x}" for x, t in (("r", "Real"), ("i", "Integer"),
                                                       ("b", "Boolean")) if plan.nbus[t]]
    store.append("row += 1")
    if decimate == 1:
        body += store
    else:
        body.append(f"if (k + 1) % {decimate} == 0:")
        body += ["    " + s for s in store]
    for j, (pos, limit) in enumerate(stops):
        if math.isinf(limit):
            continue  # |x| > inf never holds; a non-finite x fails as an output first
        ns[f"lim{j}"] = float(limit)
        body.append(f"if abs(bus_r[{int(pos)}]) > lim{j}: return {STOP_CODE + j}, k, row")

    names = sorted(ns)
    lines = ["def _make(" + ", ".join(names) + "):",
             "    def loop(k0, k1, row):",
             "        for k in range(k0, k1):",
             "            t = k * h" if t0 == 0.0 else "            t = t0 + k * h"]
    lines += ["            " + b for b in body]
    lines.append("        return -1, k1, row")
    lines.append("    return loop")
    src = "\n".join(lines)
    scope: dict[str, Any] = {}
    exec(compile(src, f"<cosim loop {m.system.name}>", "exec"), scope)  # noqa: S102
    plan.source = src
    return scope["_make"](**ns)

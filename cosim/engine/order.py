"""The Gauss-Seidel step order and the delays it implies, from the model descriptions.

The source of a connection steps before its consumer when the connected output is a
sampled-data output (``discrete``, declared without feedthrough: a controller's u, valid after
its step from t_k) or depends on the source's inputs (declared feedthrough, or no dependencies
declared); otherwise (a state output) it steps after the consumer, which then reads the output
at t_k. Contradicting wishes are decided in that order of precedence (a controller with
sampled-data outputs goes before a plant that declares no dependencies). A cycle of
feedthrough connections is an algebraic loop (:func:`algebraic_loops`).

Connections are given as ``(connection, source variable, destination variable)`` and units as
a mapping name -> object with ``md`` (fmpy's model description, FMI 2.0 or 3.0).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

__all__ = [
    "feedthrough",
    "inputs",
    "output_kind",
    "order_edges",
    "order_from_edges",
    "delayed_connections",
    "algebraic_loops",
]

#: Order-edge ranks: lower wins when two wanted edges contradict each other.
EDGE_RANK = {"sampled": 0, "feedthrough": 1, "unknown": 2, "state": 3}


def feedthrough(unit: Any, out_var: Any) -> set[str] | None:
    """Names of the inputs ``out_var`` depends on directly (None: all, i.e. unknown)."""
    for u in unit.md.outputs:
        if u.variable is out_var:
            if u.dependencies is None:
                return None
            return {d.name for d in u.dependencies if d.causality == "input"}
    return None


def inputs(unit: Any) -> set[str]:
    """Names of the unit's inputs."""
    return {v.name for v in unit.md.modelVariables if v.causality == "input"}


def output_kind(unit: Any, out_var: Any) -> str:
    """How an output reaches a consumer: ``"sampled"`` (discrete, declared without
    feedthrough: computed in doStep from the inputs at t_k, valid after the step),
    ``"feedthrough"`` (declared dependent on inputs), ``"unknown"`` (no dependencies declared
    and the component has inputs: FMI reads that as dependent on all), ``"state"`` (no
    feedthrough: the value at t_k is there before the step)."""
    deps = feedthrough(unit, out_var)
    if deps is None:
        return "unknown" if inputs(unit) else "state"
    if deps:
        return "feedthrough"
    return "sampled" if out_var.variability == "discrete" else "state"


def order_edges(conns, units: Mapping[str, Any]) -> list[tuple[int, str, str]]:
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
        kind = output_kind(units[a], src)
        out.append((EDGE_RANK[kind], b, a) if kind == "state" else (EDGE_RANK[kind], a, b))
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


def delayed_connections(conns, units: Mapping[str, Any], order: Sequence[str],
                        algorithm: str) -> list[tuple[Any, str]]:
    """Connections that carry a one-period delay: a sampled-data or declared-feedthrough
    output whose consumer steps first (Gauss-Seidel) or any such output under Jacobi.
    ``(connection, kind)`` with kind ``"sampled"`` or ``"feedthrough"``. An output without
    declared dependencies is read at t_k as a state (its sample), not counted as a delay."""
    pos = {n: i for i, n in enumerate(order)}
    out = []
    for c, src, _ in conns:
        kind = output_kind(units[c.start_element], src)
        if kind in ("state", "unknown"):  # read at t_k: the sample, not a delay
            continue
        late = algorithm == "jacobi" or pos[c.end_element] <= pos[c.start_element]
        if late:
            out.append((c, "sampled" if kind == "sampled" else "feedthrough"))
    return out


def algebraic_loops(conns, units: Mapping[str, Any]) -> list[list[str]]:
    """Cycles in the graph input -> output (direct feedthrough) -> connected input, each as
    the list of ``"Comp.var"`` names around it."""
    succ: dict[str, list[str]] = {}
    for c, _, _ in conns:
        succ.setdefault(c.start, []).append(c.end)
    for name, unit in units.items():
        ins = inputs(unit)
        for u in unit.md.outputs:
            deps = feedthrough(unit, u.variable)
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

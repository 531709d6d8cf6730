"""Cross-check an SSP system across co-simulation masters: ``cosim crosscheck SYSTEM.ssp``.

The check a tool user's CI runs on exported FMUs: the system runs in this master (Gauss-Seidel
and Jacobi) and in every independent master that is installed, each in its own algorithm, and
each host's outputs are compared with this master's run in the *same* algorithm (a Jacobi
host against this master's Jacobi run): max absolute difference per output over the
communication points t_1 .. t_N, and the wall time of the run.

Hosts (:data:`HOSTS`): ``cosim`` (this master), ``libcosim`` (libcosimpy, fixed-step Jacobi,
parameters from the SSP), ``ecos`` (ecospy, fixed-step Jacobi, ``init`` with the
SSP's one parameter-set name), ``fmpy-container`` (fmpy's container FMU,
:mod:`fmpy.container_fmu`, run by fmpy's ``simulate_fmu``; its doStep sets every component's
inputs from the last exchanged values and then steps them: Jacobi; the SSP's parameter values
become the container's parameters). A host that is not installed is reported as
``not installed``, never dropped. Every foreign host runs in a child
process (a pythonfmu FMU loaded and freed once in a process cannot be instantiated again
there by another host, and a crashing host does not take the check down).
"""

from __future__ import annotations

import importlib.util
import json
import math
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["HOSTS", "HOST_FMI", "HostResult", "add_crosscheck_parser", "cmd_crosscheck",
           "crosscheck", "fmi_versions", "format_table", "host_available", "real_outputs",
           "UNSUPPORTED"]

#: host -> (Python module it needs, algorithm it uses).
HOSTS: dict[str, tuple[str | None, str]] = {
    "libcosim": ("libcosimpy", "jacobi"),
    "ecos": ("ecospy", "jacobi"),
    "fmpy-container": ("fmpy.container_fmu", "jacobi"),
}


@dataclass
class HostResult:
    """One host's run, compared with this master's run in the same algorithm.

    ``status`` is ``"ok"``, ``"not installed"`` or ``"failed"`` (``error`` says why);
    ``max_abs`` maps ``"Comp.var"`` to the largest ``|host - cosim|`` over t_1 .. t_N.
    """

    host: str
    algorithm: str
    status: str = "ok"
    max_abs: dict[str, float] = field(default_factory=dict)
    wall_s: float = float("nan")
    error: str | None = None

    @property
    def worst(self) -> float:
        """The largest difference over all outputs (NaN when nothing was compared)."""
        return max(self.max_abs.values()) if self.max_abs else float("nan")


def host_available(host: str) -> bool:
    """True when the host's Python package is importable."""
    mod = HOSTS[host][0]
    try:
        return mod is None or importlib.util.find_spec(mod) is not None
    except (ImportError, ValueError):
        return False


def real_outputs(system) -> list[str]:
    """``"Comp.var"`` of every Real output of every component (modelDescription order)."""
    from .master import extract_fmu, load_model_description

    out = []
    for name, fmu in system.components.items():
        md = load_model_description(extract_fmu(fmu), name)
        out.extend(f"{name}.{v.name}" for v in md.modelVariables
                   if v.causality == "output" and v.type in ("Real", "Float64"))
    return out


# ------------------------------------------------------------------------------ hosts
def _run_cosim(ssp: Path, stop: float, step: float, algorithm: str,
               variables: Sequence[str]) -> tuple[dict[str, np.ndarray], float]:
    from .master import Master

    t0 = time.perf_counter()
    res = Master(ssp, step=step, algorithm=algorithm).run(stop_time=stop, record=variables)
    wall = time.perf_counter() - t0
    if not res.ok:
        raise RuntimeError(res.error)
    return {v: np.asarray(res.data[v][1:], float) for v in variables}, wall


def _run_libcosim(ssp: Path, stop: float, step: float,
                  variables: Sequence[str]) -> tuple[dict[str, np.ndarray], float]:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    ns = round(step * 1e9)
    t0 = time.perf_counter()
    ex = CosimExecution.from_ssp_file(str(ssp), step_size=ns)
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    index = {}
    for s in ex.slave_infos():
        name = s.name.decode() if isinstance(s.name, bytes) else s.name
        index[name] = s.index
    per_slave: dict[int, tuple[list[str], list[int]]] = {}
    for key in variables:
        comp, var = key.split(".", 1)
        si = index[comp]
        ref = next(v.reference for v in ex.slave_variables(si)
                   if (v.name.decode() if isinstance(v.name, bytes) else v.name) == var)
        keys, refs = per_slave.setdefault(si, ([], []))
        keys.append(key)
        refs.append(ref)
    n = round(stop / step)
    out = {k: np.empty(n) for k in variables}
    for k in range(n):
        if not ex.step(1):
            raise RuntimeError(f"libcosim: step {k} failed")
        for si, (keys, refs) in per_slave.items():
            vals = obs.last_real_values(si, refs)
            for key, v in zip(keys, vals):
                out[key][k] = v
    return out, time.perf_counter() - t0


def _system_parameter_sets(ssp: Path) -> list[str]:
    """Distinct names of the parameter sets of an SSP, system and component level (ecos
    applies one name to the whole system)."""
    from .ssp import NS, _extract_ssp, parse_xml

    root = _extract_ssp(ssp) if ssp.is_file() and ssp.suffix.lower() == ".ssp" else ssp
    doc = parse_xml((root / "SystemStructure.ssd").read_bytes(), str(root))
    names: list[str] = []
    for ps in doc.iter(f"{{{NS['ssv']}}}ParameterSet"):
        if ps.get("name", "") not in names:
            names.append(ps.get("name", ""))
    return names


def _run_ecos(ssp: Path, stop: float, step: float,
              variables: Sequence[str]) -> tuple[dict[str, np.ndarray], float]:
    from ecospy import EcosSimulation

    sets = _system_parameter_sets(ssp)
    if len(sets) > 1:
        raise RuntimeError(f"ecos applies one parameter set; the system has {len(sets)}")
    t0 = time.perf_counter()
    sim = EcosSimulation(step_size=step, ssp_path=str(ssp))
    try:
        if not sim.init(0, sets[0] if sets else None):
            raise RuntimeError("ecos: init failed")
        ids = [(k, k.replace(".", "::", 1)) for k in variables]
        n = round(stop / step)
        out = {k: np.empty(n) for k in variables}
        for k in range(n):
            sim.step(1)
            for key, ident in ids:
                out[key][k] = sim.get_real(ident)
        wall = time.perf_counter() - t0
        sim.terminate()
    finally:
        sim.free()
    return out, wall


def _container_fmu(ssp: Path, variables: Sequence[str], step: float, work: Path
                   ) -> tuple[Path, dict[str, str]]:
    """fmpy's container FMU (:mod:`fmpy.container_fmu`) of the system: its components and
    connections, the SSP's parameter values as container parameters (start values the
    container applies to the components), ``variables`` as container outputs.

    Two details of fmpy 0.3.32's container: value reference 0 is the independent variable
    ``time`` (the container's variables start at 1), and connections must carry the
    container's type names (``Float64``, ``Int32``), which ``write_configuration`` copies from
    the connectors unmapped."""
    import uuid

    import attrs
    from fmpy import read_model_description
    from fmpy.container_fmu.cli import create_container_fmu
    from fmpy.container_fmu.config import Component, Configuration, Connection
    from fmpy.model_description import (
        CoSimulation,
        DefaultExperiment,
        ModelDescription,
        ModelVariable,
    )

    from .ssp import read_system

    system = read_system(ssp)
    comps = {n: Component(name=n, filename=Path(f), modelDescription=read_model_description(
        str(f))) for n, f in system.components.items()}
    mvars = {n: {v.name: v for v in c.modelDescription.modelVariables}
             for n, c in comps.items()}
    md = ModelDescription(
        fmiVersion="2.0", modelName="CrossCheckContainer",
        instantiationToken="{" + str(uuid.uuid5(uuid.NAMESPACE_URL, str(ssp))) + "}",
        coSimulation=CoSimulation(modelIdentifier="container_fmu",
                                  canHandleVariableCommunicationStepSize=True,
                                  fixedInternalStepSize=step),
        defaultExperiment=DefaultExperiment(startTime=0.0, stepSize=step))
    md.modelVariables.append(ModelVariable(name="time", type="Real", causality="independent",
                                           variability="continuous"))
    mappings: dict[Any, list] = {}
    names: dict[str, str] = {}

    def flat(key: str) -> str:
        return "".join(ch if ch.isalnum() else "_" for ch in key)

    for key in variables:
        comp, var = key.split(".", 1)
        cv = ModelVariable(name=flat(key), type="Real", causality="output",
                           variability="continuous")
        md.modelVariables.append(cv)
        mappings[cv] = [(comps[comp], mvars[comp][var])]
        names[key] = cv.name
    for key, value in system.parameters.items():
        comp, var = key.split(".", 1)
        mv = mvars[comp][var]
        start = (("true" if value else "false") if mv.type == "Boolean"
                 else str(value) if mv.type == "String" else repr(value))
        ptype = {"Float64": "Real", "Int32": "Integer"}.get(mv.type, mv.type)  # FMI 2.0 names
        cv = ModelVariable(name="p_" + flat(key), type=ptype, causality="parameter",
                           variability=mv.variability, initial="exact")
        cv.start = start
        md.modelVariables.append(cv)
        mappings[cv] = [(comps[comp], mv)]
    ctype = {"Real": "Float64", "Integer": "Int32"}

    def connector(comp: str, var: str):
        v = mvars[comp][var]
        return attrs.evolve(v, type=ctype.get(v.type, v.type))

    conns = [Connection(startElement=comps[c.start_element],
                        startConnectors=[connector(c.start_element, c.start_connector)],
                        endElement=comps[c.end_element],
                        endConnectors=[connector(c.end_element, c.end_connector)])
             for c in system.connections]
    cfg = Configuration(parallelDoStep=False, modelDescription=md,
                        components=list(comps.values()), connections=conns,
                        variableMappings=mappings)
    (work / "unzipped").mkdir(parents=True, exist_ok=True)
    path = work / "Container.fmu"
    create_container_fmu(cfg, work / "unzipped", path)
    return path, names


def _run_container(ssp: Path, stop: float, step: float,
                   variables: Sequence[str]) -> tuple[dict[str, np.ndarray], float]:
    from fmpy import simulate_fmu

    with tempfile.TemporaryDirectory(prefix="cosim-xc-") as d:
        fmu, names = _container_fmu(ssp, variables, step, Path(d))
        t0 = time.perf_counter()
        res = simulate_fmu(str(fmu), start_time=0.0, stop_time=stop, step_size=step,
                           output_interval=step, output=list(names.values()))
        wall = time.perf_counter() - t0
    n = round(stop / step)
    return {k: np.asarray(res[c][1:n + 1], float) for k, c in names.items()}, wall


_RUNNERS = {"libcosim": _run_libcosim, "ecos": _run_ecos, "fmpy-container": _run_container}

#: Hosts known but not driven by this check (listed in the table with the reason).
UNSUPPORTED: dict[str, str] = {}

#: host -> the FMI versions it loads (measured here; a system with another version lists the
#: host as "not supported" with the reason instead of running it)
HOST_FMI: dict[str, tuple[str, ...]] = {"libcosim": ("1.0", "2.0"), "ecos": ("2.0", "3.0"),
                                        "fmpy-container": ("2.0", "3.0")}
_NO_FMI3 = {"libcosim": "libcosim loads FMI 1.0 and 2.0 only (libcosimpy 0.0.6: the execution "
                        "of a system with an FMI 3.0 component cannot be created)"}


def fmi_versions(system) -> dict[str, str]:
    """Component -> ``fmiVersion`` of its FMU (``"2.0"``, ``"3.0"``)."""
    from .master import extract_fmu, load_model_description

    return {n: str(load_model_description(extract_fmu(f), n).fmiVersion)
            for n, f in system.components.items()}


def _unsupported(host: str, versions: dict[str, str]) -> str | None:
    """Why ``host`` cannot run a system of these FMI versions (None: it can)."""
    loads = HOST_FMI.get(host)
    if loads is None:
        return None
    bad = sorted({v for v in versions.values() if v[:1] not in {x[:1] for x in loads}})
    if not bad:
        return None
    comps = ", ".join(n for n, v in versions.items() if v in bad)
    return _NO_FMI3.get(host, f"{host} loads FMI {', '.join(loads)}") + f" ({comps})"


def _child_main(argv: Sequence[str]) -> int:
    """Child process: run one foreign host, write ``npz`` (variables and ``wall_s``)."""
    a = json.loads(argv[0])
    data, wall = _RUNNERS[a["host"]](Path(a["ssp"]), a["stop"], a["step"], a["vars"])
    np.savez(a["out"], wall_s=np.float64(wall), **{f"v{i}": data[k]
                                                   for i, k in enumerate(a["vars"])})
    return 0


def _run_foreign(host: str, ssp: Path, stop: float, step: float, variables: Sequence[str],
                 timeout: float) -> tuple[dict[str, np.ndarray], float]:
    with tempfile.TemporaryDirectory(prefix="cosim-xc-") as d:
        out = Path(d) / "host.npz"
        arg = json.dumps({"host": host, "ssp": str(ssp), "stop": stop, "step": step,
                          "vars": list(variables), "out": str(out)})
        code = "import sys; from cosim.engine.crosscheck import _child_main; " \
               "sys.exit(_child_main(sys.argv[1:]))"
        proc = subprocess.run([sys.executable, "-c", code, arg], capture_output=True,
                              text=True, timeout=timeout)
        if proc.returncode != 0 or not out.is_file():
            lines = [ln for ln in proc.stderr.splitlines()
                     if "[debug]" not in ln and "[info]" not in ln]
            raise RuntimeError(f"exit status {proc.returncode}: "
                               + (" | ".join(lines[-4:]) or "no message"))
        with np.load(out) as z:
            data = {k: z[f"v{i}"] for i, k in enumerate(variables)}
            return data, float(z["wall_s"])


def crosscheck(ssp: str | Path, stop_time: float | None = None, step: float | None = None,
               hosts: Sequence[str] | None = None, timeout: float = 600.0) -> list[HostResult]:
    """Run ``ssp`` in this master (both algorithms) and in every installed foreign host.

    Parameters
    ----------
    ssp : path
        The system (anything :func:`cosim.engine.ssp.read_system` reads).
    stop_time : float, optional
        Horizon (default: the SSD's DefaultExperiment stop time).
    step : float, optional
        Communication step (default 1e-3 s); must be a whole number of nanoseconds (libcosim).
    hosts : sequence of str, optional
        Foreign hosts to try (default all of :data:`HOSTS`).
    timeout : float
        Seconds allowed per foreign host.

    Returns
    -------
    list of HostResult
        ``cosim`` Gauss-Seidel and Jacobi first (differences 0 against themselves), then one
        row per foreign host.
    """
    from .ssp import read_system

    ssp = Path(ssp)
    system = read_system(ssp)
    stop = system.stop_time if stop_time is None else float(stop_time)
    if stop is None or not (math.isfinite(stop) and stop > 0):
        raise ValueError(f"stop time {stop!r}: give --stop-time > 0 (the SSD has none)")
    h = 1e-3 if step is None else float(step)
    if not (math.isfinite(h) and h > 0):
        raise ValueError(f"step {step!r}: must be > 0")
    if abs(round(h * 1e9) - h * 1e9) > 1e-6:
        raise ValueError(f"step {h}: must be a whole number of nanoseconds")
    n = round(stop / h)
    if n < 1 or abs(n * h - stop) > 1e-9 * max(1.0, stop):
        raise ValueError(f"stop time {stop}: not a whole number of steps of {h}")
    for hname in hosts or ():
        if hname not in HOSTS:
            raise ValueError(f"host {hname!r}: known hosts are {', '.join(HOSTS)}")
    variables = real_outputs(system)
    versions = fmi_versions(system)
    own: dict[str, tuple[dict[str, np.ndarray], float]] = {}
    rows = []
    for alg in ("gauss-seidel", "jacobi"):
        data, wall = _run_cosim(ssp, stop, h, alg, variables)
        own[alg] = (data, wall)
        rows.append(HostResult("cosim", alg, max_abs={v: 0.0 for v in variables}, wall_s=wall))
    for hname in hosts or list(HOSTS):
        alg = HOSTS[hname][1]
        why = UNSUPPORTED.get(hname) or _unsupported(hname, versions)
        if why:
            rows.append(HostResult(hname, alg, status="not supported", error=why))
            continue
        if not host_available(hname):
            rows.append(HostResult(hname, alg, status="not installed"))
            continue
        try:
            data, wall = _run_foreign(hname, ssp, stop, h, variables, timeout)
        except Exception as exc:  # noqa: BLE001 - a failing host is a row, not a crash
            rows.append(HostResult(hname, alg, status="failed", error=str(exc)))
            continue
        ref = own[alg][0]
        diffs = {v: float(np.max(np.abs(data[v] - ref[v]))) if len(ref[v]) else 0.0
                 for v in variables}
        rows.append(HostResult(hname, alg, max_abs=diffs, wall_s=wall))
    return rows


def format_table(rows: Sequence[HostResult], outputs: Sequence[str] | None = None) -> str:
    """A markdown table: host, algorithm, status, max |diff| per output (or the chosen
    ``outputs``), the worst difference and the wall time."""
    cols = list(outputs) if outputs is not None else sorted(
        {k for r in rows for k in r.max_abs}, key=lambda k: k)
    head = ["host", "algorithm", "status", "max abs diff (all outputs)", *cols, "wall (s)"]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for r in rows:
        status = r.status if r.error is None else f"{r.status}: {r.error[:120]}"
        cells = [r.host, r.algorithm, status,
                 "" if not r.max_abs else f"{r.worst:.3g}",
                 *[f"{r.max_abs[c]:.3g}" if c in r.max_abs else "" for c in cols],
                 "" if math.isnan(r.wall_s) else f"{r.wall_s:.2f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def cmd_crosscheck(args) -> int:
    """``cosim crosscheck``: print the table; exit 1 when a host differs beyond ``--tol`` or
    failed, 2 for bad options."""
    if not (math.isfinite(args.tol) and args.tol >= 0):
        print(f"cosim crosscheck: error: --tol {args.tol!r}: must be >= 0", file=sys.stderr)
        return 2
    try:
        rows = crosscheck(args.system, stop_time=args.stop_time, step=args.step,
                          hosts=args.host)
    except ValueError as exc:
        print(f"cosim crosscheck: error: {exc}", file=sys.stderr)
        return 2
    outputs = args.output
    if outputs is None:  # the exchanged signals as columns (every output is in the max column)
        from .ssp import read_system

        outputs = list(dict.fromkeys(c.start for c in read_system(args.system).connections))
    print(format_table(rows, outputs))
    bad = [r for r in rows if r.status == "failed"
           or (r.status == "ok" and not r.worst <= args.tol)]
    for r in bad:
        what = r.error if r.status == "failed" else f"max abs difference {r.worst:.3g}"
        print(f"cosim crosscheck: {r.host} ({r.algorithm}): {what} (tolerance {args.tol:g})",
              file=sys.stderr)
    return 1 if bad else 0


def add_crosscheck_parser(subparsers: Any):
    """Register ``cosim crosscheck SYSTEM.ssp [--stop-time T] [--step H] [--tol X]
    [--host NAME ...] [--output Comp.var ...]``."""
    p = subparsers.add_parser(
        "crosscheck", help="run an SSP in this master and every installed master, compare",
        description="Run the system in this master (Gauss-Seidel and Jacobi) and in every "
                    "independent master installed (libcosim, ecos, fmpy's container FMU), "
                    "each in its own algorithm; compare each with this master in the same "
                    "algorithm.")
    p.add_argument("system", help="SSP archive, folder or .ssd")
    p.add_argument("--stop-time", type=float, default=None,
                   help="horizon in s (default: the SSD's DefaultExperiment)")
    p.add_argument("--step", type=float, default=1e-3, help="communication step (default 1e-3)")
    p.add_argument("--tol", type=float, default=0.0,
                   help="largest accepted max abs difference (default 0: exact)")
    p.add_argument("--host", nargs="+", default=None, choices=list(HOSTS),
                   help="foreign hosts to try (default: all)")
    p.add_argument("--output", nargs="+", default=None, metavar="COMP.VAR",
                   help="outputs shown as table columns (default: the connected outputs; the "
                        "max column covers every output)")
    p.set_defaults(func=cmd_crosscheck)
    return p

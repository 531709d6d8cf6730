"""Hosts of the native FMUs run as subprocesses by ``tests/test_native_hosts.py``.

``python _native_scenarios.py master SSP STEPS OUT.npz [jacobi]``: this project's master.
``python _native_scenarios.py fmpy FMI SSP STEPS OUT.npz [Comp=FMU ...]``: a plain Gauss-Seidel
loop on fmpy's ``FMU2Slave`` (FMI 2) or ``FMU3Slave`` (FMI 3), the order, connections and
parameters of the SSP (``Comp=FMU`` swaps a component's FMU, e.g. for its FMI 3.0 twin), the
same calls in the same sequence as the master and the C host (see ``c_host/loop_host.c``).

Both write every Real output of every component after initialisation and after each period
(row k: time t_k) to OUT.npz, keys ``"Comp.var"`` and ``time``, plus ``wall_s``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

H = 1e-3
ROOT = Path(__file__).resolve().parents[1]


def run_master(ssp: str, steps: int, out: str, algorithm: str = "gauss-seidel") -> None:
    from cosim.engine.master import Master

    res = Master(ssp, step=H, algorithm=algorithm).run(stop_time=steps * H)
    if not res.ok:
        raise SystemExit(f"master run failed: {res.error}")
    d = res.data
    arrays = {k: np.asarray(d[k]) for k in d.dtype.names if d[k].dtype == np.float64}
    np.savez(out, wall_s=res.wall_s, **arrays)


def run_fmpy(fmi: int, ssp: str, steps: int, out: str, overrides: list[str]) -> None:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    from cosim.engine.master import Master

    with Master(ssp, step=H) as m:
        order, system = list(m.order), m.system
    fmus = {n: Path(p) for n, p in system.components.items()}
    for o in overrides:
        name, _, path = o.partition("=")
        fmus[name] = Path(path)
    comps = {}
    for name in order:
        d = extract(str(fmus[name]))
        md = read_model_description(d)
        if int(md.fmiVersion[0]) != fmi:
            raise SystemExit(f"{name}: FMI {md.fmiVersion}, asked for {fmi}")
        cls = FMU2Slave if fmi == 2 else FMU3Slave
        slave = cls(guid=md.guid, unzipDirectory=d, instanceName=name,
                    modelIdentifier=md.coSimulation.modelIdentifier)
        vars_ = {v.name: v for v in md.modelVariables}
        outs = [v for v in md.modelVariables if v.causality == "output"
                and v.type in ("Real", "Float64")]
        comps[name] = (slave, vars_, outs)
    get = (lambda s, vr: s.getReal(vr)) if fmi == 2 else (lambda s, vr: s.getFloat64(vr))
    put = (lambda s, vr, x: s.setReal(vr, x)) if fmi == 2 else \
        (lambda s, vr, x: s.setFloat64(vr, x))
    values = {}  # (comp, var) -> current output value
    inputs = {n: [] for n in order}  # comp -> [(dst vr, (src comp, src var))]
    for cn in system.connections:
        dst = comps[cn.end_element][1][cn.end_connector]
        inputs[cn.end_element].append((dst.valueReference,
                                       (cn.start_element, cn.start_connector)))

    def read(name):
        slave, _, outs = comps[name]
        vals = get(slave, [v.valueReference for v in outs])
        for v, x in zip(outs, vals):
            values[(name, v.name)] = x

    def apply(name):
        ins = inputs[name]
        if ins:
            put(comps[name][0], [vr for vr, _ in ins], [values[src] for _, src in ins])

    t_stop = steps * H
    for name in order:
        comps[name][0].instantiate()
    for name in order:
        slave, vars_, _ = comps[name]
        if fmi == 2:
            slave.setupExperiment(startTime=0.0, stopTime=t_stop)
        for key, value in system.parameters.items():
            comp, _, vname = key.partition(".")
            if comp != name:
                continue
            v = vars_[vname]
            if v.type in ("Real", "Float64"):
                put(slave, [v.valueReference], [float(value)])
            elif v.type == "Boolean":
                slave.setBoolean([v.valueReference], [bool(value)])
            elif v.type in ("Integer", "Int32"):
                (slave.setInteger if fmi == 2 else slave.setInt32)([v.valueReference],
                                                                   [int(value)])
            else:
                slave.setString([v.valueReference], [str(value)])
        if fmi == 2:
            slave.enterInitializationMode()
        else:
            slave.enterInitializationMode(startTime=0.0, stopTime=t_stop)
    for name in order:
        read(name)
    for name in order:
        apply(name)
        read(name)
    for name in order:
        comps[name][0].exitInitializationMode()
    for name in order:
        read(name)
    keys = [(n, v.name) for n in order for v in comps[n][2]]
    rows = np.empty((steps + 1, len(keys)))
    rows[0] = [values[k] for k in keys]
    t0 = time.perf_counter()
    for k in range(steps):
        t = k * H
        for name in order:
            apply(name)
            slave = comps[name][0]
            if fmi == 2:
                slave.doStep(currentCommunicationPoint=t, communicationStepSize=H)
            else:
                _, terminate, _, _ = slave.doStep(currentCommunicationPoint=t,
                                                  communicationStepSize=H)
                if terminate:
                    raise SystemExit(f"{name}: doStep asked to terminate at t={t}")
            read(name)
        rows[k + 1] = [values[key] for key in keys]
    wall = time.perf_counter() - t0
    for name in order:
        comps[name][0].terminate()
        comps[name][0].freeInstance()
    arrays = {f"{n}.{v}": rows[:, j] for j, (n, v) in enumerate(keys)}
    np.savez(out, wall_s=wall, time=np.arange(steps + 1) * H, **arrays)


def main(argv: list[str]) -> None:
    sys.path.insert(0, str(ROOT))
    if argv[0] == "master":
        run_master(argv[1], int(argv[2]), argv[3], *(argv[4:5] or []))
    elif argv[0] == "fmpy":
        run_fmpy(int(argv[1]), argv[2], int(argv[3]), argv[4], argv[5:])
    else:
        raise SystemExit(f"unknown scenario {argv[0]!r}")
    print("DONE")


if __name__ == "__main__":
    main(sys.argv[1:])

"""Benchmarks and reference runs for the co-simulation master.

* :func:`build_paper_fmus` / :func:`paper_ssp`: the paper loop as FMUs and an SSP file.
* :func:`bench_paper`: the paper IT2-AFSTC run (20 s at 1 ms) through the FMUs under this
  master and the same run in-process; wall times, per-period overhead
  ((FMU - in-process) / periods) and, optionally, libcosimpy's wall time on the same SSP.
* :func:`bench_small`: per-period master + FMI cost on three pythonfmu FMUs that do no work,
  next to a naive fmpy ``FMU2Slave`` loop (``getReal``/``setReal`` with lists per step).
* :func:`run_libcosim`: run an SSP under libcosimpy (Jacobi) and collect chosen variables.
* :func:`reference_loop`: the paper loop in-process from the math packages (the contract's
  per-period timing), used when ``cosim.study.inprocess`` is not importable.
* :func:`profile_paper`: cProfile of the master on the paper loop (top entries as text).
"""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cosim.engine.master import Master
from cosim.engine.ssp import Connection, System, write_ssp
from cosim.study.paper_ssp import write_paper_ssp

__all__ = [
    "build_paper_fmus",
    "paper_ssp",
    "bench_paper",
    "bench_small",
    "run_libcosim",
    "libcosim_installed",
    "reference_loop",
    "profile_paper",
    "PAPER_FMU_NAMES",
]

ROOT = Path(__file__).resolve().parents[1]
PAPER_FMU_NAMES = {"IT2-AFSTC": "IT2AFSTC", "FSTC": "FSTC", "FSMC": "FSMC"}


def build_paper_fmus(out: str | Path) -> Path:
    """Run ``build_fmus.py --out OUT`` (once: skipped when the FMUs are there)."""
    out = Path(out)
    need = ["IT2AFSTC.fmu", "FSTC.fmu", "FSMC.fmu", "TwoLinkArm.fmu", "Reference.fmu"]
    if not all((out / n).is_file() for n in need):
        subprocess.run([sys.executable, str(ROOT / "build_fmus.py"), "--out", str(out)],
                       check=True, capture_output=True, text=True, cwd=str(ROOT))
    return out


def paper_ssp(out_dir: str | Path, controller: str = "IT2-AFSTC",
              fmu_dir: str | Path | None = None, coriolis: str = "paper",
              parameters: dict[str, Any] | None = None) -> Path:
    """Write ``<out_dir>/paper_<controller>.ssp`` (builds the FMUs into ``out_dir/fmus`` when
    ``fmu_dir`` is None).  ``coriolis="paper"`` sets ``Arm.coriolis_paper = true``."""
    out_dir = Path(out_dir)
    fmus = Path(fmu_dir) if fmu_dir is not None else build_paper_fmus(out_dir / "fmus")
    params = {"Arm.coriolis_paper": coriolis == "paper", "Arm.mass_variation": True,
              "Arm.disturbance": True}  # the paper's plant (the arm FMU's defaults: nominal)
    params.update(parameters or {})
    name = PAPER_FMU_NAMES.get(controller, controller)
    return write_paper_ssp(out_dir / f"paper_{name}.ssp", fmus / f"{name}.fmu",
                           fmus / "TwoLinkArm.fmu", fmus / "Reference.fmu", parameters=params)


def reference_loop(controller: str = "IT2-AFSTC", h: float = 1e-3, t_end: float = 2.0,
                   coriolis: str = "paper", x0=(1.2, 0.4, 0.0, 0.0),
                   substep: float | None = None, integrator: str = "dp5"
                   ) -> dict[str, np.ndarray]:
    """The paper loop in-process (contract timing): t_k = k h; u_k = ctrl.step(t_k, x(t_k),
    ref(t_k)); the arm advances [t_k, t_k+1] with u_k.  Row k: x(t_k), x_d(t_k), u_k."""
    from fmu_controller.controllers import make_controller, paper_config
    from fmu_plant.arm import ArmParams, ArmSimulator
    from fmu_plant.reference import SinusoidReference

    ctrl = make_controller(paper_config(controller))
    sim = ArmSimulator(ArmParams(coriolis=coriolis), x0=list(x0), substep=substep,
                       integrator=integrator)
    ref = SinusoidReference()
    n = int(round(t_end / h))
    xs = np.empty((n + 1, 4))
    us = np.empty((n + 1, 2))
    rs = np.empty((n + 1, 6))
    x = np.array(x0, dtype=float)
    for k in range(n + 1):
        t = k * h
        r = ref.evaluate(t)
        u = ctrl.step(t, x, r)
        xs[k], us[k], rs[k] = x, u, r
        if k < n:
            x = sim.advance(t, h, u)
    return {"time": np.arange(n + 1) * h, "x": xs, "u": us, "ref": rs}


def _inprocess(controller: str, h: float, t_end: float, coriolis: str,
               integrator: str = "dp5", substep: float | None = None):
    try:
        from cosim.study.inprocess import run_closed_loop
    except ImportError:
        return None
    from fmu_controller.controllers import paper_config
    from fmu_plant.arm import ArmParams

    return run_closed_loop(paper_config(controller), arm_params=ArmParams(coriolis=coriolis),
                           h=h, t_end=t_end, substep=substep, integrator=integrator)


def run_libcosim(ssp: str | Path, step: float, stop_time: float,
                 variables: Sequence[str] = (), record: bool = True,
                 isolate: bool = True) -> dict[str, Any]:
    """Run an SSP under libcosimpy (fixed step, Jacobi) and read ``variables`` after each step.

    ``isolate`` runs libcosim in a child process: a pythonfmu FMU that fmpy already loaded and
    freed in this process fails to instantiate a second time under libcosim ("[ctor]
    findClass: module has no attribute ..."), and a separate process also keeps the timing
    clean.

    Returns
    -------
    dict
        ``time`` (t_1 .. t_N), one array per variable (rows 1..N of this master's records),
        ``wall_s`` (stepping only).
    """
    if isolate:
        import json
        import tempfile

        with tempfile.TemporaryDirectory(prefix="cosim-lc-") as d:
            out_file = Path(d) / "lc.npz"
            code = (
                "import json, sys, numpy as np\n"
                "from bench.master_cases import run_libcosim\n"
                "a = json.loads(sys.argv[1])\n"
                "r = run_libcosim(a['ssp'], a['step'], a['stop'], a['vars'], a['record'], "
                "isolate=False)\n"
                "np.savez(a['out'], **{k: np.asarray(v) for k, v in r.items()})\n"
            )
            arg = json.dumps({"ssp": str(ssp), "step": step, "stop": stop_time,
                              "vars": list(variables), "record": record, "out": str(out_file)})
            proc = subprocess.run([sys.executable, "-c", code, arg], cwd=str(ROOT),
                                  capture_output=True, text=True)
            if proc.returncode != 0:
                err = [ln for ln in proc.stderr.splitlines() if "[debug]" not in ln
                       and "[info]" not in ln]
                raise RuntimeError("libcosim run failed:\n" + "\n".join(err[-15:]))
            with np.load(out_file) as z:
                res: dict[str, Any] = {k: z[k] for k in z.files}
        res["wall_s"] = float(res["wall_s"])
        return res
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    ns = int(round(step * 1e9))
    if abs(ns - step * 1e9) > 1e-6:
        raise ValueError(f"step {step} is not a whole number of nanoseconds")
    ex = CosimExecution.from_ssp_file(str(ssp), step_size=ns)
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    index = {}
    for s in ex.slave_infos():
        name = s.name.decode() if isinstance(s.name, bytes) else s.name
        index[name] = s.index
    refs: list[tuple[str, int, int, Any]] = []
    for key in variables:
        comp, var = key.split(".", 1)
        si = index[comp]
        for v in ex.slave_variables(si):
            vname = v.name.decode() if isinstance(v.name, bytes) else v.name
            if vname == var:
                refs.append((key, si, v.reference, v.type))
                break
        else:
            raise KeyError(f"libcosim: {key} not found")
    n = int(round(stop_time / step))
    out: dict[str, Any] = {k: np.empty(n) for k, *_ in refs}
    t0 = time.perf_counter()
    if record:
        real = CosimVariableType.REAL.value
        for k in range(n):
            ex.step(1)
            for key, si, ref, vtype in refs:
                if vtype == real:
                    out[key][k] = obs.last_real_values(si, [ref])[0]
                else:
                    out[key][k] = obs.last_integer_values(si, [ref])[0]
    else:
        ex.step(n)
    out["wall_s"] = time.perf_counter() - t0
    out["time"] = np.arange(1, n + 1) * step
    return out


def bench_paper(t_end: float = 20.0, h: float = 1e-3, work_dir: str | Path | None = None,
                fmu_dir: str | Path | None = None, libcosim: bool = True,
                controller: str = "IT2-AFSTC", integrator: str = "dp5",
                substep: float | None = None) -> dict[str, Any]:
    """Paper run through the FMUs under this master vs in-process; wall times and overhead.

    ``integrator``/``substep``: the arm's (default DP5 at 1e-3 s; ``"rk4"``, 1e-4 is
    DESIGN.md's RK4 setting; see the plant tests for their accuracy).

    Returns
    -------
    dict
        ``fmu_wall_s`` (stepping loop), ``fmu_total_s`` (with instantiation/initialisation),
        ``inprocess_wall_s``, ``overhead_us_per_period`` = (FMU - in-process) / periods,
        ``periods``, ``libcosim_wall_s`` (or None), ``status``.
    """
    import tempfile

    work = Path(work_dir) if work_dir else Path(tempfile.mkdtemp(prefix="cosim-bench-"))
    ssp = paper_ssp(work, controller, fmu_dir)
    m = Master(ssp, step=h)
    t0 = time.perf_counter()
    arm = {"Arm.integrator": integrator}
    if substep is not None:
        arm["Arm.substep"] = substep
    res = m.run(stop_time=t_end, params=arm)
    total = time.perf_counter() - t0
    periods = int(round(t_end / h))
    t0 = time.perf_counter()
    traj = _inprocess(controller, h, t_end, "paper", integrator, substep)
    if traj is None:
        reference_loop(controller, h, t_end)
    inproc = time.perf_counter() - t0
    out: dict[str, Any] = {
        "periods": periods,
        "integrator": integrator,
        "substep": substep,
        "status": res.status,
        "fmu_wall_s": res.wall_s,
        "fmu_total_s": total,
        "inprocess_wall_s": inproc,
        "inprocess_runner": "cosim.study.inprocess" if traj is not None else "bench.reference_loop",
        "overhead_us_per_period": (res.wall_s - inproc) / periods * 1e6,
        "libcosim_wall_s": None,
    }
    if libcosim and not libcosim_installed():
        # the peer is the dev extra's: skip it (as the fuzzy group skips pyit2fls)
        print("[master] libcosimpy not installed: its peer timing is skipped", file=sys.stderr)
        out["libcosim"] = "not installed"
    elif libcosim:
        lc = run_libcosim(ssp, h, t_end, record=False)
        out["libcosim_wall_s"] = lc["wall_s"]
    return out


def libcosim_installed() -> bool:
    """True when the libcosimpy peer (dev extra) is importable."""
    import importlib.util

    return importlib.util.find_spec("libcosimpy") is not None


def bench_small(n_steps: int = 20000, h: float = 1e-3, work_dir: str | Path | None = None,
                naive: bool = True) -> dict[str, Any]:
    """Per-period cost of master + FMI on three pythonfmu FMUs doing (almost) nothing:
    a ramp source feeding two sampled feedthroughs (Gauss-Seidel, all outputs recorded)."""
    import tempfile

    sys.path.insert(0, str(ROOT / "tests"))
    from fmus.build_test_fmus import build_all

    work = Path(work_dir) if work_dir else Path(tempfile.mkdtemp(prefix="cosim-bench-"))
    f = build_all(work / "fmus")
    system = System(name="small", components={"S": f["Ramp"], "A": f["Feedthrough"],
                                               "B": f["Feedthrough"]},
                    connections=[Connection("S", "y", "A", "u"), Connection("A", "y", "B", "u")])
    ssp = write_ssp(work / "small.ssp", system)
    m = Master(ssp, step=h)
    res = m.run(stop_time=n_steps * h)
    out = {"periods": n_steps, "master_us_per_period": res.wall_s / n_steps * 1e6}
    if naive:
        out["naive_fmpy_us_per_period"] = _naive_fmpy(m, n_steps, h) / n_steps * 1e6
    return out


def _naive_fmpy(m: Master, n_steps: int, h: float) -> float:
    """A straightforward fmpy loop (lists, per-step getReal/setReal via FMU2Slave)."""
    units = [m.units[n] for n in m.order]
    for u in units:
        u.instantiate(False)
        u.slave.setupExperiment(startTime=0.0)
        u.slave.enterInitializationMode()
        u.slave.exitInitializationMode()
    by = {u.name: u for u in units}
    vr = {(u.name, v.name): v.valueReference for u in units for v in u.md.modelVariables}
    conns = [(c.start_element, c.start_connector, c.end_element, c.end_connector)
             for c in m.system.connections]
    outs = {u.name: [v.valueReference for v in u.md.modelVariables if v.causality == "output"]
            for u in units}
    rows = []
    t0 = time.perf_counter()
    for k in range(n_steps):
        t = k * h
        for u in units:
            for a, av, b, bv in conns:
                if b == u.name:
                    by[b].slave.setReal([vr[(b, bv)]], by[a].slave.getReal([vr[(a, av)]]))
            u.slave.doStep(t, h)
        row = [t + h]
        for u in units:
            row += u.slave.getReal(outs[u.name])
        rows.append(row)
    wall = time.perf_counter() - t0
    for u in units:
        u.free(True)
    return wall


def profile_paper(t_end: float = 2.0, h: float = 1e-3, fmu_dir: str | Path | None = None,
                  top: int = 25) -> str:
    """cProfile the master on the paper loop; the ``top`` entries by internal time."""
    import cProfile
    import io
    import pstats
    import tempfile

    work = Path(tempfile.mkdtemp(prefix="cosim-prof-"))
    ssp = paper_ssp(work, "IT2-AFSTC", fmu_dir)
    m = Master(ssp, step=h)
    pr = cProfile.Profile()
    pr.enable()
    m.run(stop_time=t_end)
    pr.disable()
    s = io.StringIO()
    pstats.Stats(pr, stream=s).sort_stats("tottime").print_stats(top)
    return s.getvalue()


def cases(workdir: str | Path) -> list[dict[str, Any]]:
    """Measured rows for ``python -m bench``: the master on no-work FMUs, and the paper's
    IT2-AFSTC run (20 s at 1 ms) through the FMUs vs in-process vs libcosim."""
    workdir = Path(workdir)
    small = bench_small(work_dir=workdir / "small")
    paper = bench_paper(work_dir=workdir / "paper")
    rk4 = bench_paper(work_dir=workdir / "paper", libcosim=False, integrator="rk4",
                      substep=1e-4)
    return [
        {"name": "master + FMI, 3 no-work pythonfmu FMUs (us/period)", **small},
        {"name": "paper IT2-AFSTC 20 s @ 1 ms, FMUs vs in-process (arm DP5 1e-3 s)", **paper},
        {"name": "paper IT2-AFSTC 20 s @ 1 ms, FMUs vs in-process (arm RK4 1e-4 s)", **rk4},
    ]


if __name__ == "__main__":  # pragma: no cover - manual use
    import json

    print(json.dumps(bench_small(), indent=2))
    print(json.dumps(bench_paper(), indent=2))


def jacobi_vs_gauss_seidel(t_end: float = 20.0, h: float = 1e-3,
                           fmu_dir: str | Path | None = None,
                           work_dir: str | Path | None = None) -> dict[str, Any]:
    """The delay a Jacobi host (libcosim) adds: the paper IT2-AFSTC loop under this master in
    Jacobi and Gauss-Seidel mode, metrics (``cosim.study.metrics.compute_metrics``) of both and the
    differences Jacobi - Gauss-Seidel."""
    import tempfile

    from cosim.engine.results import sample_aligned
    from cosim.study.metrics import compute_metrics

    work = Path(work_dir) if work_dir else Path(tempfile.mkdtemp(prefix="cosim-jgs-"))
    ssp = paper_ssp(work, "IT2-AFSTC", fmu_dir)
    out: dict[str, Any] = {}
    for alg in ("gauss-seidel", "jacobi"):
        r = Master(ssp, step=h, algorithm=alg).run(stop_time=t_end)
        if not r.ok:
            raise RuntimeError(r.error)
        a = sample_aligned(r.data)
        e = np.column_stack([a["Reference.q_ref[1]"] - a["Arm.q[1]"],
                             a["Reference.q_ref[2]"] - a["Arm.q[2]"]])
        u = np.column_stack([a["Controller.u[1]"], a["Controller.u[2]"]])
        out[alg] = compute_metrics(a["time"], e, u, h)
    out["jacobi_minus_gauss_seidel"] = {
        k: (np.asarray(out["jacobi"][k]) - np.asarray(out["gauss-seidel"][k])).tolist()
        for k in out["gauss-seidel"]
        if k in out["jacobi"] and np.asarray(out["gauss-seidel"][k]).dtype.kind == "f"
    }
    return out

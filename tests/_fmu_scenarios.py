"""FMU scenarios run in subprocesses by the tests: ``python _fmu_scenarios.py NAME FMU_DIR ...``.

Each scenario prints one line ``RESULT <json>``. The hosts are plain fmpy ``FMU2Slave`` loops
(and libcosimpy for ``libcosim``); nothing here imports the FMUs' code except the in-process
reference computations, which use the project's own packages.
"""

from __future__ import annotations

import json
import math
import os
import sys
from ctypes import byref
from pathlib import Path

H = 1e-3
ARM_X = ["q[1]", "q[2]", "dq[1]", "dq[2]"]
ARM_REF = ["q_ref[1]", "q_ref[2]", "dq_ref[1]", "dq_ref[2]", "ddq_ref[1]", "ddq_ref[2]"]
U = ["u[1]", "u[2]"]
#: The paper's printed plant on the arm FMU (whose own defaults are the nominal arm).
PAPER_PLANT = {"coriolis_paper": True, "mass_variation": True, "disturbance": True}
CTRL_OUT = ["u[1]", "u[2]", "s[1]", "s[2]", "e[1]", "e[2]", "gain_a[1]", "gain_a[2]",
            "gain_b[1]", "gain_b[2]", "sigma_min_G"]


class Host:
    """One fmpy FMU2Slave instance with a capturing logger."""

    _extracted: dict[str, str] = {}
    _by_instance: dict[str, Host] = {}

    def __init__(self, fmu_dir: str, name: str, instance: str = "inst", logging: bool = True):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import (
            FMU2Slave,
            calloc,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
            free,
        )
        from fmpy.logging import addLoggerProxy

        path = str(Path(fmu_dir) / f"{name}.fmu")
        self.md = read_model_description(path)
        if path not in Host._extracted:
            Host._extracted[path] = extract(path)
        self.unzip = Host._extracted[path]
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.messages: list[tuple[int, str, str]] = []
        Host._by_instance[instance] = self

        def logger(env, inst, status, category, message):
            # fmpy's logger proxy keeps one logger for the whole process (the last one
            # added): a message goes to the host of the instance that logged it
            host = Host._by_instance.get((inst or b"").decode(), self)
            host.messages.append((int(status), (category or b"").decode(),
                                  (message or b"").decode()))
            if os.environ.get("FMU_SCENARIO_ECHO"):
                print("LOG", int(status), (message or b"").decode(), file=sys.stderr)

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(cb))
        self._cb = cb
        self._logger = logger
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzip,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=instance)
        self.logging = logging
        self.fmu.instantiate(callbacks=cb, loggingOn=logging)

    def init(self, params: dict | None = None, t0: float = 0.0) -> None:
        self.fmu.setupExperiment(startTime=t0)
        self.fmu.enterInitializationMode()
        for name, value in (params or {}).items():
            self.set(name, value)
        self.fmu.exitInitializationMode()

    def set(self, name: str, value) -> None:
        t = self.types[name]
        if t == "Real":
            self.fmu.setReal([self.vr[name]], [float(value)])
        elif t == "Boolean":
            self.fmu.setBoolean([self.vr[name]], [bool(value)])
        elif t == "String":
            self.fmu.setString([self.vr[name]], [str(value)])
        else:
            self.fmu.setInteger([self.vr[name]], [int(value)])

    def set_reals(self, names, values) -> None:
        self.fmu.setReal([self.vr[n] for n in names], [float(v) for v in values])

    def get_reals(self, names) -> list[float]:
        return self.fmu.getReal([self.vr[n] for n in names])

    def outputs(self) -> list:
        reals = [v.name for v in self.md.modelVariables
                 if v.causality == "output" and v.type == "Real"]
        ints = [v.name for v in self.md.modelVariables
                if v.causality == "output" and v.type == "Integer"]
        out = self.get_reals(reals)
        if ints:
            out += self.fmu.getInteger([self.vr[n] for n in ints])
        return out

    def step(self, t: float, h: float = H) -> int:
        """doStep; return the FMI status (0 ok, 2 discard, ...)."""
        from fmpy.fmi1 import FMICallException

        try:
            self.fmu.doStep(t, h)
            return 0
        except FMICallException as exc:
            return exc.status

    def free(self) -> None:
        from fmpy.fmi1 import FMICallException

        try:  # refused (fmi2Error) after a failed initialization, as in the native FMUs
            self.fmu.terminate()
        except FMICallException:
            pass
        self.fmu.fmi2FreeInstance(self.fmu.component)

    def try_init(self, params: dict | None = None) -> int:
        """init; return the status of the failing call (3: a refused parameter) or 0."""
        from fmpy.fmi1 import FMICallException

        try:
            self.init(params)
            return 0
        except FMICallException as exc:
            return exc.status


def result(**kw) -> None:
    print("RESULT " + json.dumps(kw), flush=True)


def ctrl_inputs(k: int) -> list[float]:
    """A deterministic, smooth input sequence for the controller tests."""
    t = k * H
    x = [1.2 * math.cos(t), 0.4 + 0.3 * math.sin(2 * t), -1.2 * math.sin(t), 0.6 * math.cos(2 * t)]
    r = [math.sin(t), math.cos(t), math.cos(t), -math.sin(t), -math.sin(t), -math.cos(t)]
    return x + r


# ----------------------------------------------------------------------------- closed loops
def fmpy_loop(fmu_dir: str, ctrl_name: str, n_steps: int, jacobi: bool, params=None,
              accumulate: bool = False, ctrl_params=None):
    """Paper loop under plain fmpy; rows k hold x(t_k), x_d(t_k), u_k (Gauss-Seidel) or the
    values exchanged at t_k (Jacobi: the plant gets u_(k-1)). ``accumulate``: the host's clock
    is ``t += H`` in floats (as ecos keeps it) instead of ``k * H``."""
    c = Host(fmu_dir, ctrl_name, "Controller", logging=False)
    p = Host(fmu_dir, "TwoLinkArm", "Arm", logging=False)
    r = Host(fmu_dir, "Reference", "Reference", logging=False)
    c.init(ctrl_params)
    p.init({**PAPER_PLANT, **(params or {})})
    r.init()
    rows = []
    u_prev = c.get_reals(U)
    t_acc = 0.0
    for k in range(n_steps):
        t = t_acc if accumulate else k * H
        t_acc += H
        x = p.get_reals(ARM_X)
        xd = r.get_reals(ARM_REF)
        if jacobi:
            u_prev = c.get_reals(U)
        c.set_reals(ARM_X + ARM_REF, x + xd)
        if jacobi:
            p.set_reals(U, u_prev)
            assert c.step(t) == 0 and p.step(t) == 0 and r.step(t) == 0
            u = c.get_reals(U)
        else:
            assert c.step(t) == 0
            u = c.get_reals(U)
            p.set_reals(U, u)
            assert p.step(t) == 0
            assert r.step(t) == 0
        rows.append(x + xd[:2] + u + c.get_reals(["s[1]", "s[2]"]))
    for h in (c, p, r):
        h.free()
    return rows


def inprocess_rows(ctrl_config: str, n_steps: int):
    """The same loop in this process by ``cosim.study.inprocess.run_closed_loop`` (no FMI).

    No fallback: if the in-process runner fails or returns another length, the scenario fails
    (a comparison against a silently substituted reference would prove nothing about it).
    """
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    import numpy as np

    from cosim.study.inprocess import run_closed_loop
    from fmu_controller.controllers import paper_config
    from fmu_plant.arm import ArmParams

    traj = run_closed_loop(paper_config(ctrl_config), arm_params=ArmParams(coriolis="paper"),
                           h=H, t_end=n_steps * H)
    cols = []
    for name in ("q", "dq", "q_ref", "u", "s"):
        arr = np.asarray(getattr(traj, name))
        if arr.shape[0] != n_steps:
            raise ValueError(f"run_closed_loop: {name} has {arr.shape[0]} rows, expected "
                             f"{n_steps}")
        cols.append(arr.reshape(n_steps, -1))
    return np.hstack(cols).tolist(), "cosim.study.inprocess.run_closed_loop"


def max_diff(a, b) -> float:
    """Largest |a - b| over two records of equal shape; fails on NaN/inf or a length mismatch.

    Raises ``ValueError`` naming the row (and column) where the records cannot be compared, so
    a scenario never reports a small difference over a truncated or non-finite record.
    """
    if len(a) != len(b):
        raise ValueError(f"max_diff: records have {len(a)} and {len(b)} rows")
    m = 0.0
    for k, (ra, rb) in enumerate(zip(a, b)):
        if len(ra) != len(rb):
            raise ValueError(f"max_diff: row {k} has {len(ra)} and {len(rb)} columns")
        for j, (x, y) in enumerate(zip(ra, rb)):
            if not (math.isfinite(x) and math.isfinite(y)):
                raise ValueError(f"max_diff: row {k}, column {j} is not finite ({x}, {y})")
            m = max(m, abs(x - y))
    return m


def sc_closed_loop(fmu_dir: str, ctrl_name: str = "IT2AFSTC", config: str = "IT2-AFSTC",
                   n: str = "2000") -> None:
    n_steps = int(n)
    a = fmpy_loop(fmu_dir, ctrl_name, n_steps, jacobi=False)
    b, label = inprocess_rows(config, n_steps)
    finite = all(math.isfinite(v) for row in a for v in row)
    result(max_diff=max_diff(a, b), reference=label, rows=len(a), finite=finite,
           last=a[-1])


def libcosim_loop(fmu_dir: str, ctrl_name: str, n_steps: int):
    """The paper loop under libcosimpy (its fixed-step algorithm is Jacobi)."""
    from fmpy import read_model_description
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    md = {k: read_model_description(str(Path(fmu_dir) / f"{n}.fmu"))
          for k, n in (("c", ctrl_name), ("p", "TwoLinkArm"), ("r", "Reference"))}
    vr = {k: {v.name: v.valueReference for v in m.modelVariables} for k, m in md.items()}
    ex = CosimExecution.from_step_size(step_size=int(round(H * 1e9)))
    idx = {}
    for k, n, inst in (("c", ctrl_name, "Controller"), ("p", "TwoLinkArm", "Arm"),
                       ("r", "Reference", "Reference")):
        idx[k] = ex.add_local_slave(CosimLocalSlave(fmu_path=str(Path(fmu_dir) / f"{n}.fmu"),
                                                    instance_name=inst))
    for name in PAPER_PLANT:  # the paper's plant (the arm FMU's defaults: the nominal arm)
        ex.boolean_initial_value(idx["p"], vr["p"][name], True)
    for name in ARM_X:
        ex.connect_real_variables(idx["p"], vr["p"][name], idx["c"], vr["c"][name])
    for name in ARM_REF:
        ex.connect_real_variables(idx["r"], vr["r"][name], idx["c"], vr["c"][name])
    for name in U:
        ex.connect_real_variables(idx["c"], vr["c"][name], idx["p"], vr["p"][name])
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    rows = []

    def snapshot():
        x = obs.last_real_values(idx["p"], [vr["p"][n] for n in ARM_X])
        xd = obs.last_real_values(idx["r"], [vr["r"][n] for n in ARM_REF])
        u = obs.last_real_values(idx["c"], [vr["c"][n] for n in U])
        s = obs.last_real_values(idx["c"], [vr["c"][n] for n in ("s[1]", "s[2]")])
        return list(x), list(xd), list(u), list(s)

    ok = True
    for _k in range(n_steps):
        ok = ex.step() and ok
        x, xd, u, s = snapshot()
        rows.append(x + xd[:2] + u + s)  # values at t_(k+1) (x, x_d) and u_k, s_k
    ex.stop()
    return rows, ok


def fmpy_jacobi_rows(fmu_dir: str, ctrl_name: str, n_steps: int):
    """Plain fmpy Jacobi loop, recorded like the libcosim observer (after each step)."""
    c = Host(fmu_dir, ctrl_name, "Controller", logging=False)
    p = Host(fmu_dir, "TwoLinkArm", "Arm", logging=False)
    r = Host(fmu_dir, "Reference", "Reference", logging=False)
    c.init()
    p.init(PAPER_PLANT)
    r.init()
    rows = []
    for k in range(n_steps):
        t = k * H
        x = p.get_reals(ARM_X)
        xd = r.get_reals(ARM_REF)
        u_prev = c.get_reals(U)
        c.set_reals(ARM_X + ARM_REF, x + xd)
        p.set_reals(U, u_prev)
        assert c.step(t) == 0 and p.step(t) == 0 and r.step(t) == 0
        rows.append(p.get_reals(ARM_X) + r.get_reals(ARM_REF)[:2] + c.get_reals(U)
                    + c.get_reals(["s[1]", "s[2]"]))
    for h in (c, p, r):
        h.free()
    return rows


def sc_libcosim(fmu_dir: str, ctrl_name: str = "IT2AFSTC", n: str = "2000") -> None:
    n_steps = int(n)
    a, ok = libcosim_loop(fmu_dir, ctrl_name, n_steps)
    b = fmpy_jacobi_rows(fmu_dir, ctrl_name, n_steps)
    gs = fmpy_loop(fmu_dir, ctrl_name, n_steps, jacobi=False)
    # Jacobi vs Gauss-Seidel: the delay of one sample on u, measured (not a test tolerance).
    gs_x_next = [row[:4] for row in gs[1:]]
    jac_x = [row[:4] for row in b[:-1]]
    result(max_diff=max_diff(a, b), ok=ok, rows=len(a),
           jacobi_vs_gauss_seidel_x=max_diff(jac_x, gs_x_next))


# ----------------------------------------------------------------------------- state
def _drive(host: Host, kind: str, k0: int, n_steps: int) -> list:
    out = []
    for k in range(k0, k0 + n_steps):
        if kind == "controller":
            host.set_reals(ARM_X + ARM_REF, ctrl_inputs(k))
        elif kind == "plant":
            host.set_reals(U, [3.0 * math.sin(k * H * 3), -2.0 * math.cos(k * H * 2)])
        assert host.step(k * H) == 0, host.messages
        out.append(host.outputs())
    return out


def sc_state(fmu_dir: str, name: str, kind: str, *pairs: str) -> None:
    """Rollback, serialized copy, reset and a state from before initialization, each
    replayed; ``pairs``: parameters ``name=value`` of every instance."""
    params = {k: float(v) for k, v in (p.split("=") for p in pairs)}
    a = Host(fmu_dir, name, "A")
    a.init(params)
    first = _drive(a, kind, 0, 60)
    s0 = a.fmu.getFMUstate()
    # a controller with a boundary layer (phi > 0): where its s is inside the layer, z
    # integrates s / phi, not sign(s), so the state holds values other than -1, 0, 1
    layer = ([si / ph if ph else None for si, ph in
              zip(a.get_reals(["s[1]", "s[2]"]), a.get_reals(["phi[1]", "phi[2]"]))]
             if "phi[1]" in a.vr else [])
    y1 = _drive(a, kind, 60, 40)
    a.fmu.setFMUstate(s0)
    y2 = _drive(a, kind, 60, 40)
    a.fmu.setFMUstate(s0)
    y3 = _drive(a, kind, 60, 40)
    blob = a.fmu.serializeFMUstate(s0)
    b = Host(fmu_dir, name, "B")
    b.init(params)
    _drive(b, kind, 0, 5)  # B is elsewhere: the deserialised state must override everything
    sb = b.fmu.deSerializeFMUstate(blob)
    b.fmu.setFMUstate(sb)
    y4 = _drive(b, kind, 60, 40)
    b.fmu.freeFMUstate(sb)
    a.fmu.freeFMUstate(s0)
    # fmi2Reset returns to the freshly instantiated state
    a.fmu.reset()
    a.init(params)
    y5 = _drive(a, kind, 0, 100)
    c = Host(fmu_dir, name, "C")
    c.init(params)
    y6 = _drive(c, kind, 0, 100)
    # state saved before initialization, restored after some steps
    d = Host(fmu_dir, name, "D")
    s_inst = d.fmu.getFMUstate()
    d.init(params)
    _drive(d, kind, 0, 10)
    d.fmu.setFMUstate(s_inst)
    d.init(params)
    y7 = _drive(d, kind, 0, 100)
    for h in (a, b, c, d):
        h.free()
    result(
        restore_equal=y1 == y2,
        restore_again_equal=y1 == y3,
        deserialized_equal=y1 == y4,
        reset_equal_fresh=y5 == y6,
        reset_equal_first=y5[:60] == first and y5[60:] == y1,
        before_init_state_equal=y7 == y6,
        changed=y1[0] != y1[-1],
        s_over_phi=layer,
        state_bytes=len(blob),
    )


# ----------------------------------------------------------------------------- bad inputs
def sc_bad(fmu_dir: str) -> None:
    out = {}

    def ctrl_case(label, params=None, override=None, k_bad=3):
        h = Host(fmu_dir, "IT2AFSTC", label)
        statuses = [h.try_init(params)]
        for k in range(6):
            vals = ctrl_inputs(k)
            names = ARM_X + ARM_REF
            if statuses[0] == 0:  # after a refused parameter only reset or free is allowed
                h.set_reals(names, vals)
            if override and k == k_bad:
                for n, v in override.items():
                    h.set(n, v)
            statuses.append(h.step(k * H))
        out[label] = {"statuses": statuses, "messages": [m[2] for m in h.messages],
                      "log_status": [m[0] for m in h.messages], "u": h.get_reals(U)}
        h.free()

    ctrl_case("nan_q1", override={"q[1]": float("nan")})
    ctrl_case("inf_dqref2", override={"dq_ref[2]": float("inf")})
    ctrl_case("neg_gamma", params={"gamma_f[1]": -1.0})
    ctrl_case("zero_lambda", params={"lambda[2]": 0.0})
    ctrl_case("neg_range", params={"q_range": -0.5})
    ctrl_case("huge_q", override={"q[1]": 1e308, "dq[1]": -1e308})
    # plant
    h = Host(fmu_dir, "TwoLinkArm", "arm_nan")
    h.init()
    st = []
    for k in range(4):
        h.set_reals(U, [float("nan") if k == 1 else 0.0, 0.0])
        st.append(h.step(k * H))
    out["arm_nan_u"] = {"statuses": st, "messages": [m[2] for m in h.messages]}
    h.free()
    h = Host(fmu_dir, "TwoLinkArm", "arm_m1")
    st = [h.try_init({"m1": -2.0}), h.step(0.0), h.step(H)]
    out["arm_neg_m1"] = {"statuses": st, "messages": [m[2] for m in h.messages],
                         "q": h.get_reals(ARM_X)}
    h.free()
    # a wrong-typed set is the host's error: fmi2Error, the instance stays healthy
    from fmpy.fmi1 import FMICallException

    h = Host(fmu_dir, "IT2AFSTC", "wrongtype")
    h.init()
    try:
        h.fmu.setInteger([h.vr["q[1]"]], [3])
        st = [0]
    except FMICallException as exc:
        st = [exc.status]
    st.append(h.step(0.0))
    out["wrong_type"] = {"statuses": st, "messages": [m[2] for m in h.messages],
                         "log_status": [m[0] for m in h.messages]}
    h.free()
    # logging off: the message still reaches stderr (checked by the test)
    h = Host(fmu_dir, "IT2AFSTC", "quiet", logging=False)
    out["quiet"] = {"statuses": [h.try_init({"gamma_g[1,2]": -3.0}), h.step(0.0)]}
    h.free()
    result(**out)


# ----------------------------------------------------------------------------- independence
def sc_multi(fmu_dir: str) -> None:
    n_steps = 300
    # two instances of the same FMU with different parameters, interleaved, plus other FMUs
    a = Host(fmu_dir, "IT2AFSTC", "A", logging=False)
    b = Host(fmu_dir, "IT2AFSTC", "B", logging=False)
    f = Host(fmu_dir, "FSTC", "F", logging=False)
    m = Host(fmu_dir, "FSMC", "M", logging=False)
    a.init()
    b.init({"lambda[1]": 3.0, "gamma_f[2]": 50.0})
    f.init()
    m.init()
    ya, yb, yf, ym = [], [], [], []
    for k in range(n_steps):
        for h, y in ((a, ya), (b, yb), (f, yf), (m, ym)):
            h.set_reals(ARM_X + ARM_REF, ctrl_inputs(k))
            assert h.step(k * H) == 0
            y.append(h.outputs())
    for h in (a, b, f, m):
        h.free()

    def alone(name, params=None):
        h = Host(fmu_dir, name, "alone", logging=False)
        h.init(params)
        y = []
        for k in range(n_steps):
            h.set_reals(ARM_X + ARM_REF, ctrl_inputs(k))
            assert h.step(k * H) == 0
            y.append(h.outputs())
        h.free()
        return y

    pk = sorted(mn for mn in sys.modules if mn.count(".") == 0 and "_" in mn
                and mn.split("_")[0] in ("IT2AFSTC", "FSTC", "FSMC"))
    result(a_equal=ya == alone("IT2AFSTC"),
           b_equal=yb == alone("IT2AFSTC", {"lambda[1]": 3.0, "gamma_f[2]": 50.0}),
           f_equal=yf == alone("FSTC"), m_equal=ym == alone("FSMC"),
           a_differs_from_b=ya != yb, packages=pk)


# ----------------------------------------------------------------------------- leak
def _rss_kb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1024.0


def sc_leak(fmu_dir: str, name: str = "IT2AFSTC", cycles: str = "500") -> None:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    path = str(Path(fmu_dir) / f"{name}.fmu")
    md = read_model_description(path)
    d = extract(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=d,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="leak")
    vr = {v.name: v.valueReference for v in md.modelVariables}

    def cycle():
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.setReal([vr[n] for n in ARM_X + ARM_REF], ctrl_inputs(1))
        fmu.doStep(0.0, H)
        fmu.terminate()
        fmu.fmi2FreeInstance(fmu.component)

    for _ in range(20):
        cycle()
    r0 = _rss_kb()
    n = int(cycles)
    for _ in range(n):
        cycle()
    r1 = _rss_kb()
    import sys as _sys

    result(rss_start_kb=r0, rss_end_kb=r1, growth_kb=r1 - r0, per_cycle_kb=(r1 - r0) / n,
           cycles=n, sys_path_len=len(_sys.path))


SCENARIOS = {
    "closed_loop": sc_closed_loop,
    "libcosim": sc_libcosim,
    "state": sc_state,
    "bad": sc_bad,
    "multi": sc_multi,
    "leak": sc_leak,
}



# ----------------------------------------------------------------------------- generic + const
def sc_generic(fmu_dir: str, name: str = "PendulumIT2AFSTC", toml: str = "",
               n: str = "1000") -> None:
    """Generic TOML controller FMU on a pendulum vs the same Controller object in-process."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    import numpy as np
    import tomllib

    from fmu_controller.controllers import config_from_dict, make_controller

    with open(toml, "rb") as fh:
        conf = tomllib.load(fh)
    names = conf["fmu"]["variables"]
    c = Host(fmu_dir, name, "G", logging=False)
    c.init()
    ctrl = make_controller(config_from_dict(dict(conf["controller"])))

    def pend(x, tau):  # m = 1, l = 0.5, b = 0.1, g = 9.8; explicit Euler with 10 sub-steps
        th, w = x
        for _ in range(10):
            acc = (tau - 0.1 * w - 9.8 * 0.5 * math.sin(th)) / 0.25
            th, w = th + 1e-4 * w, w + 1e-4 * acc
        return [th, w]

    xa = [0.5, 0.0]
    xb = [0.5, 0.0]
    diff = 0.0
    for k in range(int(n)):
        t = k * H
        ref = [0.3 * math.sin(t), 0.3 * math.cos(t), -0.3 * math.sin(t)]
        c.set_reals(names["state"] + names["reference"], xa + ref)
        assert c.step(t) == 0
        ua = c.get_reals(names["control"])
        ub = ctrl.step(t, np.array(xb), np.array(ref)).tolist()
        if not (math.isfinite(ua[0]) and math.isfinite(ub[0])):
            raise ValueError(f"generic: u is not finite at step {k} ({ua[0]}, {ub[0]})")
        diff = max(diff, abs(ua[0] - ub[0]))
        xa = pend(xa, ua[0])
        xb = pend(xb, ub[0])
    err = abs(xa[0] - 0.3 * math.sin(int(n) * H))
    c.free()
    result(max_diff=diff, final_error=err)


def sc_const(fmu_dir: str, name: str, n: str, *pairs: str) -> None:
    """Constant inputs (vr=value) for n steps, then the listed output vrs (C host twin)."""
    h = Host(fmu_dir, name, "c_host", logging=False)
    h.init()
    ins = [p.split("=") for p in pairs if "=" in p]
    outs = [int(p) for p in pairs if "=" not in p]
    st = 0
    for k in range(int(n)):
        h.fmu.setReal([int(a) for a, _ in ins], [float(b) for _, b in ins])
        st = h.step(k * H)
        if st:
            break
    result(status=st, outputs=h.fmu.getReal(outs))


def sc_float_clock(fmu_dir: str, ctrl_name: str = "IT2AFSTC", n: str = "20000") -> None:
    """The paper loop with the host clock accumulated in floats vs computed as k h."""
    acc = fmpy_loop(fmu_dir, ctrl_name, int(n), jacobi=False, accumulate=True)
    ref = fmpy_loop(fmu_dir, ctrl_name, int(n), jacobi=False)
    t, drift = 0.0, 0.0
    for k in range(int(n)):
        drift = max(drift, abs(t - k * H))
        t += H
    result(max_diff=max_diff(acc, ref), clock_drift_over_h=drift / H, rows=len(acc))


def sc_sample_period(fmu_dir: str, ctrl_name: str, h: str, period: str = "") -> None:
    """A controller stepped at h (with sample_period = period when given): its warnings."""
    c = Host(fmu_dir, ctrl_name, "Controller", logging=True)
    init = c.try_init({"sample_period": float(period)} if period else None)
    for k in range(5):
        st = c.step(k * float(h), float(h))
    result(status=st, init=init, warnings=[m for s, _, m in c.messages if s == 1])


def sc_no_numpy(fmu_dir: str, name: str = "IT2AFSTC", logging: str = "0") -> None:
    """Instantiate with numpy hidden from the FMU (fmpy set up first; loggingOn = logging)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import (
        FMU2Slave,
        calloc,
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
        free,
    )
    from fmpy.logging import addLoggerProxy

    path = str(Path(fmu_dir) / f"{name}.fmu")
    md = read_model_description(path)
    messages: list[str] = []

    def logger(env, inst, status, category, message):
        messages.append((message or b"").decode())

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(logger)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(byref(cb))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="inst")
    for mod in [m for m in sys.modules if m == "numpy" or m.startswith("numpy.")]:
        sys.modules[mod] = None  # "import numpy" now raises ImportError
    try:
        fmu.instantiate(callbacks=cb, loggingOn=logging == "1")
        ok, err = True, ""
    except Exception as exc:  # fmpy raises when fmi2Instantiate returns NULL
        ok, err = False, str(exc)
    result(instantiated=ok, error=err, log=messages)


SCENARIOS.update(generic=sc_generic, const=sc_const, float_clock=sc_float_clock,
                 sample_period=sc_sample_period, no_numpy=sc_no_numpy)


# ----------------------------------------------------------------------------- hardening
def sc_harden(fmu_dir: str) -> None:
    """Bad FMI calls: each gets its status and message, the instance stays healthy."""
    from fmpy.fmi1 import FMICallException

    out = {}

    def call(f, *a):
        try:
            return 0, f(*a)
        except FMICallException as exc:
            return exc.status, None

    def logged(h, fn, *a):
        """(status, [(log status, message)]) of one call."""
        n0 = len(h.messages)
        st, _ = call(fn, *a)
        return {"status": st, "messages": [m[2] for m in h.messages[n0:]],
                "log_status": [m[0] for m in h.messages[n0:]]}

    # getters and setters given value references of another type (and unknown ones)
    h = Host(fmu_dir, "IT2AFSTC", "getter")
    h.init()
    h.set_reals(ARM_X + ARM_REF, ctrl_inputs(0))
    q1 = h.get_reals(["q[1]"])
    cases = {}
    for label, fn, args in (
            ("int_of_real", h.fmu.getInteger, ([h.vr["u[1]"]],)),
            ("bool_of_real", h.fmu.getBoolean, ([h.vr["q[1]"]],)),
            ("real_of_int", h.fmu.getReal, ([h.vr["clipped_count"]],)),
            ("string_of_real", h.fmu.getString, ([h.vr["q[1]"]],)),
            ("unknown_vr", h.fmu.getReal, ([h.vr["q[2]"], 10_000],)),
            ("set_int_of_real", h.fmu.setInteger, ([h.vr["q[1]"]], [3])),
            # the good first reference is not written either: checked before anything changes
            ("set_real_unknown", h.fmu.setReal, ([h.vr["q[1]"], 10_000], [5.0, 1.0])),
            ("set_output", h.fmu.setReal, ([h.vr["u[1]"]], [1.0])),
            ("set_fixed", h.fmu.setReal, ([h.vr["lambda[1]"]], [2.0])),
            ("step_zero", h.fmu.doStep, (0.0, 0.0)),
            ("step_nan", h.fmu.doStep, (0.0, float("nan")))):
        cases[label] = logged(h, fn, *args)
    q1_after = h.get_reals(["q[1]"])
    steps = [h.step(k * H) for k in range(3)]
    out["getter"] = {"cases": cases, "steps_after": steps, "u": h.get_reals(U),
                     "q1_kept": q1 == q1_after}
    h.free()
    # doStep before fmi2ExitInitializationMode: refused, the instance then initialises and runs
    h = Host(fmu_dir, "Reference", "early")
    h.fmu.setupExperiment(startTime=0.0)
    early = logged(h, h.fmu.doStep, 0.0, H)
    h.fmu.enterInitializationMode()
    h.fmu.exitInitializationMode()
    out["before_init"] = {"early": early, "then": [h.step(0.0), h.step(H)]}
    h.free()
    # doStep and setters after fmi2Terminate (getters are allowed)
    h = Host(fmu_dir, "TwoLinkArm", "term")
    h.init()
    st0 = h.step(0.0)
    h.fmu.terminate()
    out["after_terminate"] = {
        "before": st0,
        "step": logged(h, h.fmu.doStep, H, H),
        "set": logged(h, h.fmu.setReal, [h.vr["u[1]"]], [1.0]),
        "get": logged(h, h.fmu.getReal, [h.vr["q[1]"]])}
    h.fmu.fmi2FreeInstance(h.fmu.component)
    # deserializing garbage, then states that decode but are not ours: refused, the instance
    # unchanged
    a = Host(fmu_dir, "TwoLinkArm", "garbage")
    b = Host(fmu_dir, "TwoLinkArm", "twin")
    a.init()
    b.init()
    for host in (a, b):
        for k in range(3):
            host.set_reals(U, [1.0, -0.5])
            host.step(k * H)
    garbage = logged(a, a.fmu.deSerializeFMUstate, bytes(range(256)) * 3)
    not_state = logged(a, a.fmu.deSerializeFMUstate, b'{"a": 1}')
    bad_phase = b'{"v": {}, "phase": "bogus", "failed": null, "start_time": 0, "model": null}'
    st_deser, state = call(a.fmu.deSerializeFMUstate, bad_phase)
    bad_set = logged(a, a.fmu.setFMUstate, state) if state is not None else None
    for host in (a, b):
        for k in range(3, 6):
            host.set_reals(U, [1.0, -0.5])
            host.step(k * H)
    out["garbage_state"] = {"deserialize": garbage, "not_state": not_state,
                            "bad_phase_deserialize": st_deser, "bad_phase_set": bad_set,
                            "q_a": a.get_reals(ARM_X), "q_b": b.get_reals(ARM_X),
                            "step_after": a.step(6 * H)}
    a.free()
    b.free()
    # a Reference whose finite parameters overflow its outputs
    h = Host(fmu_dir, "Reference", "huge")
    out["huge_reference"] = {"statuses": [h.try_init({"amplitude[1]": 1e308, "omega[1]": 1e308}),
                                          h.step(0.0), h.step(H)],
                             "messages": [m[2] for m in h.messages]}
    h.free()
    # the arm's substep: too small, and too many internal steps for a long step
    h = Host(fmu_dir, "TwoLinkArm", "tiny")
    out["tiny_substep"] = {"status": h.try_init({"substep": 1e-12}),
                           "messages": [m[2] for m in h.messages]}
    h.free()
    h = Host(fmu_dir, "TwoLinkArm", "many")
    h.init({"substep": 1e-6})
    out["many_substeps"] = {"status": h.step(0.0, 1.0), "messages": [m[2] for m in h.messages]}
    h.free()
    result(**out)


SCENARIOS.update(harden=sc_harden)


# ----------------------------------------------------------------------------- sensor (issue 13)
MEAS = ["q_meas[1]", "q_meas[2]", "dq_meas[1]", "dq_meas[2]"]


def _sensor_settings(noise: float, seed: int, delay: int, quantum_q: float) -> dict:
    return {"noise_dq[1]": noise, "noise_dq[2]": noise, "seed": seed, "delay": delay,
            "quantum_q[1]": quantum_q, "quantum_q[2]": quantum_q}


def sc_sensor_loop(fmu_dir: str, ctrl_name: str, config: str, n: str, noise: str, seed: str,
                   delay: str, quantum_q: str, *overrides: str) -> None:
    """Paper loop with a Sensor FMU between arm and controller (controller, arm, sensor,
    reference) under fmpy, against run_closed_loop with the same SensorParams in-process.
    ``overrides``: name=value controller parameters (numbers or strings)."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    import numpy as np

    from cosim.study.inprocess import run_closed_loop
    from fmu_controller.controllers import paper_config
    from fmu_plant.arm import ArmParams
    from fmu_plant.sensor import SensorParams

    n_steps = int(n)
    sset = _sensor_settings(float(noise), int(seed), int(delay), float(quantum_q))
    ctrl_params, cfg_changes = {}, {}
    for pair in overrides:
        k, v = pair.split("=", 1)
        try:
            val = float(v)
        except ValueError:
            val = v
        ctrl_params[k] = val
        cfg_changes[k] = val
    c = Host(fmu_dir, ctrl_name, "Controller", logging=False)
    p = Host(fmu_dir, "TwoLinkArm", "Arm", logging=False)
    s = Host(fmu_dir, "Sensor", "Sensor", logging=False)
    r = Host(fmu_dir, "Reference", "Reference", logging=False)
    c.init(ctrl_params)
    p.init(PAPER_PLANT)
    s.init({**sset, **dict(zip(ARM_X, p.get_reals(ARM_X)))})
    r.init()
    rows = []
    for k in range(n_steps):
        t = k * H
        x = p.get_reals(ARM_X)
        y = s.get_reals(MEAS)
        xd = r.get_reals(ARM_REF)
        c.set_reals(ARM_X + ARM_REF, y + xd)
        assert c.step(t) == 0
        u = c.get_reals(U)
        p.set_reals(U, u)
        assert p.step(t) == 0
        s.set_reals(ARM_X, p.get_reals(ARM_X))
        assert s.step(t) == 0
        assert r.step(t) == 0
        rows.append(x + xd[:2] + u + c.get_reals(["s[1]", "s[2]"]))
    for h in (c, p, s, r):
        h.free()
    cfg = paper_config(config)
    if "phi[1]" in cfg_changes:
        cfg_changes["phi"] = (cfg_changes.pop("phi[1]"), cfg_changes.pop("phi[2]"))
    cfg = cfg.replace(**cfg_changes)
    sp = SensorParams(noise_std=(0.0, 0.0, float(noise), float(noise)),
                      quantum=(float(quantum_q), float(quantum_q), 0.0, 0.0), delay=int(delay),
                      seed=int(seed))
    tr = run_closed_loop(cfg, ArmParams(coriolis="paper"), h=H, t_end=n_steps * H, sensor=sp)
    ref = np.hstack([tr.q, tr.dq, tr.q_ref, tr.u, tr.s]).tolist()
    result(max_diff=max_diff(rows, ref), rows=len(rows),
           finite=all(math.isfinite(v) for row in rows for v in row))


def sc_sensor_alone(fmu_dir: str) -> None:
    """Sensor FMU on its own: noise statistics, seed reproducibility, delay, quantisation and a
    bad parameter."""
    def run(params, inputs_of_k, n):
        h = Host(fmu_dir, "Sensor", "S", logging=False)
        h.init({**params, **dict(zip(ARM_X, inputs_of_k(0)))})
        out = [h.get_reals(MEAS)]
        for k in range(n - 1):
            h.set_reals(ARM_X, inputs_of_k(k + 1))
            assert h.step(k * H) == 0
            out.append(h.get_reals(MEAS))
        h.free()
        return out

    n = 4000
    const = [0.3, -0.2, 1.0, 2.0]
    noisy = {"noise_dq[1]": 0.01, "noise_q[2]": 0.002, "seed": 9}
    a = run(noisy, lambda k: const, n)
    b = run(noisy, lambda k: const, n)
    other = run({**noisy, "seed": 10}, lambda k: const, 50)
    err_dq1 = [row[2] - const[2] for row in a]
    err_q2 = [row[1] - const[1] for row in a]
    mean = sum(err_dq1) / n
    std = math.sqrt(sum((e - mean) ** 2 for e in err_dq1) / (n - 1))
    mean2 = sum(err_q2) / n
    std2 = math.sqrt(sum((e - mean2) ** 2 for e in err_q2) / (n - 1))
    ramp = run({"delay": 3}, lambda k: [0.1 * k, -0.1 * k, 0.01 * k, 5.0], 10)
    quant = run({"quantum_q[1]": 0.05}, lambda k: [0.012 * k, 0.0, 0.0, 0.0], 10)
    # a bad parameter: init latches the failure, the step is refused
    h = Host(fmu_dir, "Sensor", "Bad", logging=True)
    status_init = 0
    try:
        h.init({"noise_q[1]": -1.0})
    except Exception as exc:  # noqa: BLE001 - fmpy raises on a non-OK status
        status_init = getattr(exc, "status", -1)
    status_step = h.step(0.0)
    msgs = [m for _, _, m in h.messages]
    result(mean=mean, std=std, mean2=mean2, std2=std2, n=n, same=a == b,
           differs=other != a[:50], exact_q1=all(row[0] == 0.3 for row in a),
           ramp=ramp, quant=quant, status_init=status_init, status_step=status_step,
           messages=msgs[-3:])


#: The Sensor cases both kinds run (tests/test_sensor_kinds.py): name -> (parameters, steps).
SENSOR_CASES = {
    "noise on every channel": ({"noise_q[1]": 2e-4, "noise_q[2]": 2e-4, "noise_dq[1]": 1e-3,
                                "noise_dq[2]": 1e-3, "seed": 0}, 3000),
    "noise, quantisation, delay": ({"noise_q[1]": 0.01, "noise_dq[2]": 0.5,
                                    "quantum_q[1]": 0.004, "quantum_dq[1]": 0.25,
                                    "quantum_dq[2]": 0.1, "delay": 3, "seed": 12345}, 1500),
    "quantisation ties and signs": ({"quantum_q[1]": 0.5, "quantum_q[2]": 0.25,
                                     "quantum_dq[1]": 1.0, "quantum_dq[2]": 0.125}, 400),
    "velocity noise, largest FMI seed": ({"noise_dq[1]": 0.3, "noise_dq[2]": 3.0,
                                          "seed": 2**31 - 1}, 3000),
    "long delay": ({"noise_q[2]": 1e-3, "delay": 250, "seed": 7}, 800),
}


def sensor_inputs(k: int) -> list[float]:
    """The true state fed to the Sensor at sample k: smooth, crossing zero, with exact ties
    of the quantisation steps above (multiples of 1/8 at every eighth sample)."""
    t = k * H
    if k % 8 == 0:
        return [(k % 28 - 14) / 8, (k % 16 - 8) / 16, -(k % 44) / 8, (k % 12 - 6) / 16]
    return [1.2 * math.cos(3 * t), -0.4 * math.sin(2 * t), 5.0 * math.sin(7 * t),
            -2.0 * math.cos(t)]


def sc_sensor_kinds(fmu_dir: str) -> None:
    """Every SENSOR_CASES case on the Sensor of fmu_dir: the measurements of every sample (as
    float.hex), a rollback through get/setFMUstate and a copy through serialized state in a
    second instance, each compared with its own continuation."""
    out = {}
    for name, (params, n) in SENSOR_CASES.items():
        h = Host(fmu_dir, "Sensor", "S", logging=False)
        h.init({**params, **dict(zip(ARM_X, sensor_inputs(0)))})
        rows = [h.get_reals(MEAS)]
        half = n // 2
        for k in range(1, n):
            if k == half:
                state = h.fmu.getFMUstate()
                blob = h.fmu.serializeFMUstate(state)
            h.set_reals(ARM_X, sensor_inputs(k))
            assert h.step((k - 1) * H) == 0, (name, k, h.messages[-3:])
            rows.append(h.get_reals(MEAS))
        # back to sample half - 1 and on again: the same measurements
        h.fmu.setFMUstate(state)
        again = _sensor_on(h, half, n)
        h.fmu.freeFMUstate(state)
        h.free()
        g = Host(fmu_dir, "Sensor", "S2", logging=False)
        g.init(params)
        g.fmu.setFMUstate(g.fmu.deSerializeFMUstate(blob))
        copied = _sensor_on(g, half, n)
        g.free()
        out[name] = {"rows": [[v.hex() for v in r] for r in rows],
                     "rollback_same": again == rows[half:half + 60],
                     "copy_same": copied == rows[half:half + 60]}
    result(cases=out)


def _sensor_on(h: Host, k0: int, n: int) -> list[list[float]]:
    """Up to 60 samples of h's Sensor from sample k0 (of n), on sensor_inputs."""
    rows = []
    for k in range(k0, min(n, k0 + 60)):
        h.set_reals(ARM_X, sensor_inputs(k))
        assert h.step((k - 1) * H) == 0
        rows.append(h.get_reals(MEAS))
    return rows


#: Measurements the Sensor refuses, both kinds (tests/test_sensor_kinds.py): name ->
#: (parameters, the true state at initialization then at each step); the last fails.
SENSOR_REFUSALS = {
    "quantisation quotient overflows": ({"quantum_q[1]": 1e-300},
                                        [[0.0] * 4, [1e10, 0.0, 0.0, 0.0]]),
    "noise beyond the largest double, delayed": ({"noise_dq[2]": 1e308, "delay": 2, "seed": 0},
                                                 [[0.0] * 4, [0.0, 0.0, 0.0, sys.float_info.max]]),
    "quantisation rounds beyond the largest double": ({"quantum_q[2]": 1e308},
                                                      [[0.0] * 4, [0.0, 1.7e308, 0.0, 0.0]]),
    "noise beyond the largest double at initialization": ({"noise_dq[2]": 1e308, "seed": 18},
                                                          [[0.0] * 4]),
}


def sc_sensor_refusals(fmu_dir: str) -> None:
    """Every SENSOR_REFUSALS case on the Sensor of fmu_dir: the status of initialization, of
    each step, and of one more step after the failure; the messages logged."""
    out = {}
    for name, (params, rows) in SENSOR_REFUSALS.items():
        h = Host(fmu_dir, "Sensor", "R", logging=True)
        statuses = [h.try_init({**params, **dict(zip(ARM_X, rows[0]))})]
        for k, x in enumerate(rows[1:]):
            h.set_reals(ARM_X, x)
            statuses.append(h.step(k * H))
        statuses.append(h.step((len(rows) - 1) * H))
        out[name] = {"statuses": statuses, "messages": [m for st, _, m in h.messages if st]}
        h.free()
    result(cases=out)


SCENARIOS.update(sensor_loop=sc_sensor_loop, sensor_alone=sc_sensor_alone,
                 sensor_kinds=sc_sensor_kinds, sensor_refusals=sc_sensor_refusals)


if __name__ == "__main__":
    SCENARIOS[sys.argv[1]](*sys.argv[2:])

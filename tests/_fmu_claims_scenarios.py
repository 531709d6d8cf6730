"""FMU scenarios of the README-claims tests: ``python _fmu_claims_scenarios.py NAME FMU_DIR ...``.

Same protocol as ``_fmu_scenarios.py`` (one line ``RESULT <json>``), same fmpy host.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(1, str(Path(__file__).resolve().parents[1]))

from _fmu_scenarios import ARM_REF, ARM_X, H, Host, U, ctrl_inputs, result  # noqa: E402


def _all_reals(host: Host) -> list[str]:
    return [v.name for v in host.md.modelVariables if v.type == "Real"]


def _snapshot(host: Host) -> dict:
    """Every Real variable and every Integer output, by name (what getReal/getInteger see)."""
    names = _all_reals(host)
    out = dict(zip(names, host.get_reals(names)))
    ints = [v.name for v in host.md.modelVariables if v.type == "Integer"]
    if ints:
        out.update(zip(ints, host.fmu.getInteger([host.vr[n] for n in ints])))
    return out


def _drive(host: Host, kind: str, k0: int, n_steps: int) -> None:
    for k in range(k0, k0 + n_steps):
        if kind == "controller":
            host.set_reals(ARM_X + ARM_REF, ctrl_inputs(k))
        elif kind == "plant":
            host.set_reals(U, [3.0 * math.sin(k * H * 3), -2.0 * math.cos(k * H * 2)])
        assert host.step(k * H) == 0, host.messages


def _diff(a: dict, b: dict) -> list:
    """Names whose values differ (NaN never equals anything; a missing name differs)."""
    return sorted(n for n in set(a) | set(b)
                  if n not in a or n not in b or not a[n] == b[n])


def sc_state_reads(fmu_dir: str, name: str, kind: str) -> None:
    """Values read right after setFMUstate / a deserialised state, before any doStep."""
    a = Host(fmu_dir, name, "A", logging=False)
    a.init()
    _drive(a, kind, 0, 60)
    at_snapshot = _snapshot(a)
    s0 = a.fmu.getFMUstate()
    _drive(a, kind, 60, 40)
    moved = _snapshot(a)
    a.fmu.setFMUstate(s0)
    after_set = _snapshot(a)
    _drive(a, kind, 60, 25)  # the stored state must survive being restored and stepped on
    a.fmu.setFMUstate(s0)
    after_set_again = _snapshot(a)
    blob = a.fmu.serializeFMUstate(s0)
    b = Host(fmu_dir, name, "B", logging=False)
    b.init()
    _drive(b, kind, 0, 7)
    sb = b.fmu.deSerializeFMUstate(blob)
    b.fmu.setFMUstate(sb)
    after_deserialize = _snapshot(b)
    b.fmu.freeFMUstate(sb)
    a.fmu.freeFMUstate(s0)
    for h in (a, b):
        h.free()
    result(moved=_diff(at_snapshot, moved), after_set=_diff(at_snapshot, after_set),
           after_set_again=_diff(at_snapshot, after_set_again),
           after_deserialize=_diff(at_snapshot, after_deserialize), n_values=len(at_snapshot))


def sc_outputs_vs_inprocess(fmu_dir: str, fmu_name: str, config: str, n: str) -> None:
    """Every controller output of the FMU vs the same Controller object in this process."""
    import numpy as np

    from fmu_controller.controllers import make_controller, paper_config

    ctrl = make_controller(paper_config(config))
    c = Host(fmu_dir, fmu_name, "C", logging=False)
    c.init()
    names = ["u[1]", "u[2]", "s[1]", "s[2]", "e[1]", "e[2]", "gain_a[1]", "gain_a[2]",
             "gain_b[1]", "gain_b[2]", "sigma_min_G"]
    first_diff = None
    s_signs = set()
    b_nonzero = 0
    for k in range(int(n)):
        t = k * H
        # a state sweeping both signs of s (larger swings than ctrl_inputs alone)
        inp = ctrl_inputs(k)
        inp[0] -= 2.0 * math.sin(7 * t)
        inp[2] += 3.0 * math.cos(7 * t)
        inp[1] += 0.6 * math.cos(5 * t)
        inp[3] += -2.0 * math.sin(5 * t)
        c.set_reals(ARM_X + ARM_REF, inp)
        assert c.step(t) == 0, c.messages
        got = c.get_reals(names)
        ctrl.step(t, np.array(inp[:4]), np.array(inp[4:]))
        s, e, gains, smin = ctrl.output_values()
        want = (list(ctrl.u) + list(s) + list(e) + [g[0] for g in gains]
                + [g[1] for g in gains] + [smin])
        if first_diff is None and got != [float(w) for w in want]:
            first_diff = {"step": k, "fmu": dict(zip(names, got)),
                          "inprocess": dict(zip(names, map(float, want)))}
        s_signs.update(("+" if si > 0 else "-") + str(i) for i, si in enumerate(s))
        b_nonzero += sum(1 for g in gains if g[1] != 0.0)
    c.free()
    result(first_diff=first_diff, s_signs=sorted(s_signs), b_nonzero=b_nonzero)


SCENARIOS = {"state_reads": sc_state_reads, "outputs_vs_inprocess": sc_outputs_vs_inprocess}

if __name__ == "__main__":
    SCENARIOS[sys.argv[1]](*sys.argv[2:])

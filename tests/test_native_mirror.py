"""The native controller FMUs mirror the Python slaves' parameters of issue 11.

* the universe centres (``q_centre[i]``, ``dq_centre[i]``, ``s_centre[i]`` of the paper
  controllers; ``state_centre[i]``, ``s_centre[i]`` and the ``[lo, hi]`` universes of a TOML
  controller): controller_model.c (through the model shim) against the numpy
  :class:`~fmu_controller.controllers.Controller` with the same centres, per step within
  1e-12 relative; with zero centres the model steps as a controller without centres;
* ``sample_period``: checked first (> 0, the Python slave's message) and the warn-once when
  the host's step differs, in the model file and in the built FMUs of both kinds under fmpy
  (``tests/_native_mirror_cases.py`` in a subprocess: status warning, category
  logStatusWarning, the same text, once), where the native FMU with non-zero centres also
  equals the pythonfmu FMU per step;
* the grid snap of the glue and the models is the pythonfmu FMUs' rule (1e-3 h0).
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import tomllib
from _native_controller import ROOT, NativeModel, build_model_library

from fmu_controller.config import config_from_dict, paper_config
from fmu_controller.controllers import Controller

TOL = 1e-12
MODEL_OK, MODEL_ERROR = 0, 3
ARM_X = ["q[1]", "q[2]", "dq[1]", "dq[2]"]
ARM_REF = ["q_ref[1]", "q_ref[2]", "dq_ref[1]", "dq_ref[2]", "ddq_ref[1]", "ddq_ref[2]"]
CASES = Path(__file__).resolve().parent / "_native_mirror_cases.py"
_PENDULUM = tomllib.loads((ROOT / "examples" / "pendulum_it2afstc.toml").read_text())

#: non-zero centres of the arm controllers (q, dq, s) and the numpy fields they stand for
ARM_CENTRES = {"q_centre[1]": 0.4, "q_centre[2]": -0.3, "dq_centre[1]": 0.25,
               "dq_centre[2]": -0.5, "s_centre[1]": 0.2, "s_centre[2]": -0.15}
ARM_STATE_CENTRE = (0.4, -0.3, 0.25, -0.5)
ARM_S_CENTRE = (0.2, -0.15)


def _rel(a, b) -> float:
    a, b = np.atleast_1d(np.asarray(a, float)), np.atleast_1d(np.asarray(b, float))
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300)))


@pytest.fixture(scope="module")
def model_libs(tmp_path_factory):
    cache = {}

    def get(name: str, toml=None):
        if name not in cache:
            cache[name] = build_model_library(name, tmp_path_factory.mktemp("m" + name), toml)
        return cache[name]

    return get


def _arm_inputs(rng: np.random.Generator, t: float) -> tuple[list, list]:
    x = (np.array([0.9, 0.2, 0.1, -0.3]) + rng.normal(0, 0.9, 4)).tolist()
    r = [math.sin(t), math.cos(t), math.cos(t), -math.sin(t), -math.sin(t), -math.cos(t)]
    return x, r


def _compare_arm(m: NativeModel, ctrl: Controller, steps: int, seed: int,
                 exact: bool = False) -> tuple[float, int]:
    """Step the model and ``ctrl`` on the same inputs; the largest relative difference of u
    and of the gains, and the number of steps with a clipped input."""
    rng = np.random.default_rng(seed)
    worst, clipped = 0.0, 0
    for k in range(steps):
        t = k * 1e-3
        x, r = _arm_inputs(rng, t)
        for nm, v in zip(ARM_X + ARM_REF, x + r):
            m.set(nm, v)
        assert m.do_step(t, 1e-3) == (MODEL_OK, "")
        u = ctrl.step_values(t, x, r)
        s, _, gains, smin = ctrl.output_values()
        got_u = [m.get("u[1]"), m.get("u[2]")]
        got_g = [m.get("gain_a[1]"), m.get("gain_a[2]"), m.get("gain_b[1]"), m.get("gain_b[2]")]
        want_g = [gains[0][0], gains[1][0], gains[0][1], gains[1][1]]
        if exact:
            assert got_u == list(u) and got_g == [float(g) for g in want_g], k
        worst = max(worst, _rel(got_u, u), _rel(got_g, want_g),
                    _rel([m.get("s[1]"), m.get("s[2]")], s), _rel(m.get("sigma_min_G"), smin))
        assert m.get("clipped_count") == ctrl.clipped_count, k
        clipped += ctrl.clipped_count > 0
    return worst, clipped


@pytest.mark.parametrize("name, paper", [("IT2AFSTC", "IT2-AFSTC"), ("FSTC", "FSTC"),
                                         ("FSMC", "FSMC")])
def test_arm_centres_equal_numpy_per_step(model_libs, name, paper):
    """q_centre, dq_centre, s_centre move the universes as numpy's state_centre/s_centre."""
    m = NativeModel(*model_libs(name))
    for nm, v in ARM_CENTRES.items():
        m.set(nm, v)
    status, log = m.initialize()
    assert status == MODEL_OK
    # s has no universe of its own without the fuzzy gains: s_centre is inert, and logged
    inert = [] if name == "IT2AFSTC" else [nm for nm in ARM_CENTRES if nm.startswith("s_")]
    assert [ln.split(" = ")[0].removeprefix("parameter ") for ln in log.splitlines()] == inert
    cfg = paper_config(paper).replace(state_centre=ARM_STATE_CENTRE, s_centre=ARM_S_CENTRE)
    worst, clipped = _compare_arm(m, Controller(cfg), 300, seed=7)
    assert worst <= TOL
    assert clipped > 0  # the inputs reach past the shifted universes (the clip is exercised)
    # the centres matter: the same run without them differs
    m0 = NativeModel(*model_libs(name))
    assert m0.initialize() == (MODEL_OK, "")
    worst0, _ = _compare_arm(m0, Controller(paper_config(paper)), 300, seed=7)
    assert worst0 <= TOL
    assert m0.get("u[1]") != m.get("u[1]")


def test_zero_centres_step_as_no_centres(model_libs):
    """Centres set to 0 (explicitly, a negative zero too) give bit-identical steps to the
    start values (numpy: None, the paper's [-r, r])."""
    a, b = NativeModel(*model_libs("IT2AFSTC")), NativeModel(*model_libs("IT2AFSTC"))
    a.set("q_centre[1]", -0.0)
    a.set("s_centre[2]", 0.0)
    for mm in (a, b):
        assert mm.initialize() == (MODEL_OK, "")
    rng = np.random.default_rng(2)
    for k in range(200):
        x, r = _arm_inputs(rng, k * 1e-3)
        for mm in (a, b):
            for nm, v in zip(ARM_X + ARM_REF, x + r):
                mm.set(nm, v)
            assert mm.do_step(k * 1e-3, 1e-3)[0] == MODEL_OK
        assert [a.get(n) for n in ("u[1]", "u[2]", "gain_a[1]", "gain_b[2]")] == \
            [b.get(n) for n in ("u[1]", "u[2]", "gain_a[1]", "gain_b[2]")]


def test_generic_universes_lo_hi_equal_numpy(model_libs):
    """A TOML controller with ``state_universe``/``s_universe`` ([lo, hi]): its FMU's
    state_centre/s_centre start values are the midpoints and the model equals numpy."""
    toml = {**_PENDULUM, "controller": {k: v for k, v in _PENDULUM["controller"].items()
                                        if k not in ("state_radius", "s_radius")}}
    toml["controller"]["state_universe"] = [[-0.2, 0.8], [-1.5, 2.5]]
    toml["controller"]["s_universe"] = [[-0.5, 1.5]]
    lib = model_libs("PendulumUniverses", toml)
    m = NativeModel(*lib)
    assert (m.get("state_centre[1]"), m.get("state_centre[2]"), m.get("s_centre[1]")) == \
        ((-0.2 + 0.8) / 2, (-1.5 + 2.5) / 2, (-0.5 + 1.5) / 2)
    assert m.initialize() == (MODEL_OK, "")
    ctrl = Controller(config_from_dict(toml["controller"]))
    rng = np.random.default_rng(4)
    worst = 0.0
    for k in range(200):
        t = k * 1e-3
        x = [0.3 + rng.normal(0, 0.6), rng.normal(0, 1.5)]
        r = [math.sin(t), math.cos(t), -math.sin(t)]
        for nm, v in zip(["theta", "dtheta", "theta_ref", "dtheta_ref", "ddtheta_ref"], x + r):
            m.set(nm, v)
        assert m.do_step(t, 1e-3) == (MODEL_OK, "")
        u = ctrl.step_values(t, x, r)
        worst = max(worst, _rel(m.get("tau"), u))
        assert m.get("clipped_count") == ctrl.clipped_count
    assert worst <= TOL
    m.set("state_centre[2]", math.inf)
    st, msg = m.initialize()
    assert st == MODEL_ERROR and "parameter state_centre[2] = inf is not finite" in msg


@pytest.mark.parametrize("var, value, text", [
    ("sample_period", 0.0, "parameter sample_period = 0.0 is out of range: must be finite "
                           "and > 0"),
    ("sample_period", math.nan, "parameter sample_period = nan is out of range"),
    ("q_centre[2]", math.nan, "parameter q_centre[2] = nan is not finite"),
    ("dq_centre[1]", -math.inf, "parameter dq_centre[1] = -inf is not finite"),
    ("s_centre[2]", math.inf, "parameter s_centre[2] = inf is not finite"),
])
def test_bad_new_parameters(model_libs, var, value, text):
    m = NativeModel(*model_libs("IT2AFSTC"))
    m.set(var, value)
    m.set("lambda[1]", -1.0)  # checked after sample_period, before the centres
    st, msg = m.initialize()
    assert st == MODEL_ERROR
    if var == "sample_period":
        assert text in msg and "lambda" not in msg
    else:
        assert "lambda[1] = -1.0" in msg
        m.set("lambda[1]", 5.0)
        st, msg = m.initialize()
        assert st == MODEL_ERROR and text in msg


def test_sample_period_warning_once(model_libs):
    """A step other than sample_period: the Python slave's text, once per initialization;
    within 1e-6 sample_period: silent."""
    m = NativeModel(*model_libs("FSMC"))
    assert m.initialize() == (MODEL_OK, "")
    assert m.do_step(0.0, 1e-3 * (1 + 0.9e-6)) == (MODEL_OK, "")
    assert m.do_step(1e-3, 2e-3) == (MODEL_OK, "the communication step 0.002 s differs from "
                                     "sample_period = 0.001 s; the control law runs at the "
                                     "communication step (with fmpy's simulate_fmu pass "
                                     "output_interval=0.001)\n")
    assert m.do_step(3e-3, 2e-3) == (MODEL_OK, "")
    assert m.do_step(5e-3, 5e-3) == (MODEL_OK, "")
    m.set("sample_period", 2e-3)
    assert m.initialize() == (MODEL_OK, "")
    assert m.do_step(0.0, 2e-3) == (MODEL_OK, "")
    st, msg = m.do_step(2e-3, 1e-3)
    assert st == MODEL_OK and msg.startswith("the communication step 0.001 s differs from "
                                             "sample_period = 0.002 s")


def test_grid_tolerance_is_the_pythonfmu_one():
    """One snapping rule: the C glue and models use MODEL_GRID_TOLERANCE (directly or through
    model.h's model_grid_time), the value of the pythonfmu adapter's GRID_SLACK."""
    from fmu_export.pythonfmu_adapter import FmiAdapter

    model_h = (ROOT / "fmu_export" / "c" / "model.h").read_text()
    value = float(re.search(r"#define MODEL_GRID_TOLERANCE (\S+)", model_h).group(1))
    assert value == FmiAdapter.GRID_SLACK
    for f in ("fmu_export/c/fmu_instance.c", "fmu_plant/c/reference_model.c",
              "fmu_controller/c/controller_model.c"):
        text = (ROOT / f).read_text()
        uses_rule = "MODEL_GRID_TOLERANCE" in text or "model_grid_time(" in text
        assert uses_rule and "1e-6 *" not in text.replace(
            "SAMPLE_PERIOD_TOLERANCE", ""), f


# --- the built FMUs under fmpy ---------------------------------------------------------------

def test_grid_snap_same_rule_in_both_kinds():
    """Times 5e-4 h off the grid are snapped, 2e-3 h off are not: the pythonfmu Reference and
    the native ones (FMI 2.0, 3.0) alike (the native glue used 1e-6 h before)."""
    from _fmu_support import built_fmus
    from _native_support import native_fmus

    nat = native_fmus()
    _run_case("snap", built_fmus() / "Reference.fmu", nat / "native" / "Reference.fmu",
              nat / "native-fmi3" / "Reference.fmu")


def _run_case(*args: str | Path) -> str:
    proc = subprocess.run([sys.executable, str(CASES), *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0 and proc.stdout.strip().endswith("ok"), \
        f"{args}: rc={proc.returncode}\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc.stdout


def test_fmus_with_centres_and_another_step_agree():
    """pythonfmu IT2AFSTC.fmu and the native ones (FMI 2.0, 3.0) under fmpy with non-zero
    centres and a step of 2 sample periods: u, s, the gains within 1e-12 per step, and the
    sample_period warning once in each (status warning, logStatusWarning, the same text)."""
    from _fmu_support import built_fmus
    from _native_support import native_fmus

    nat = native_fmus()
    out = _run_case("agree", built_fmus() / "IT2AFSTC.fmu", nat / "native" / "IT2AFSTC.fmu",
                    nat / "native-fmi3" / "IT2AFSTC.fmu")
    assert "max relative difference" in out


# --- the reference of a TOML controller (signal_reference_model.c) ---------------------------

_SIGNAL_TOML = {
    "fmu": {"variables": {"reference": [f"{'d' * o}r[{i}]" for o in range(4) for i in (1, 2)]}},
    "controller": {"n": 3, "p": 2, "k": 2, "lam": [2.0, 3.0], "gamma_f": [20.0, 20.0],
                   "gamma_g": [[0.001, 0.001], [0.001, 0.001]], "gamma_a": [200.0, 200.0],
                   "gamma_b": [20.0, 20.0], "g_hat0": [[1.0, 0.0], [0.0, 1.0]],
                   "state_radius": [1.0] * 6, "s_radius": [1.0, 1.0]},
    "reference": {"offset": [-0.3, 0.25], "amplitude": [[0.2, -0.7], [1.5, 0.05]],
                  "omega": [[1.0, 3.7], [0.4, 12.0]], "phase": [[0.0, 0.3], [-1.1, 2.0]],
                  "step_height": [[0.1, -0.4], [2.0, 0.3]],
                  "step_time": [[1.0, 0.35], [0.05, 0.9]],
                  "step_rise": [[0.2, 0.05], [0.1, 0.5]]},
}


def build_signal_model(toml: dict, folder: Path) -> tuple[Path, list]:
    """Compile signal_reference_model.c for the reference FMU of ``toml`` with the model shim
    (its variable table from the pythonfmu GenericReference's model description)."""
    import json
    from xml.etree import ElementTree as ET

    from _native_controller import CFLAGS, EXPORT_C, MODEL_SHIM, _native_variables

    from fmu_export import native_build
    from fmu_export.fmu_slaves import GenericReference

    cls = type("SigRef", (GenericReference,), {"fmu_config": json.dumps(toml)})
    slave = cls(instance_name="native-test")
    xml = ET.tostring(slave.to_xml())
    nv = _native_variables()
    variables = nv.parse_variables(xml)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "model_variables.h").write_text(nv.variables_header(variables, "SigRef", "{t}"))
    (folder / "model_variables.c").write_text(nv.variables_source(variables))
    (folder / "signal_reference_config.h").write_text(
        native_build._signal_reference_header(toml, slave.declaration))
    plant = ROOT / "fmu_plant" / "c"
    lib = folder / "libsig.so"
    cmd = ["gcc", *CFLAGS, "-shared", f"-I{folder}", f"-I{plant}", f"-I{EXPORT_C}",
           str(plant / "signal_reference.c"), str(plant / "signal_reference_model.c"),
           str(folder / "model_variables.c"), str(EXPORT_C / "model_common.c"),
           str(MODEL_SHIM), "-lm", "-o", str(lib)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return lib, variables


@pytest.fixture(scope="module")
def signal_model(tmp_path_factory):
    return build_signal_model(_SIGNAL_TOML, tmp_path_factory.mktemp("sig"))


def test_signal_reference_equals_numpy(signal_model):
    """signal_reference_model.c publishes SignalReference.values(t_(k+1)) bit for bit (libm's
    sin, cos, tanh as Python's math), derivatives up to n = 3, sums of sinusoids and steps."""
    from fmu_plant.reference import SignalReference

    m = NativeModel(*signal_model)
    names = _SIGNAL_TOML["fmu"]["variables"]["reference"]
    sig = SignalReference(2, 3, **_SIGNAL_TOML["reference"])
    assert m.initialize() == (MODEL_OK, "")
    assert [m.get(nm) for nm in names] == sig.values(0.0)
    h = 1e-2
    for k in range(150):
        assert m.do_step(k * h, h) == (MODEL_OK, "")
        assert [m.get(nm) for nm in names] == sig.values((k + 1) * h), k
    # parameters: a changed value is used; the Python slave's checks and messages
    m.set("omega[2,2]", 5.0)
    m.set("step_rise[1,2]", 0.3)
    assert m.initialize(0.5)[0] == MODEL_OK
    tab = {k: [list(r) for r in v] if isinstance(v[0], list) else list(v)
           for k, v in _SIGNAL_TOML["reference"].items()}
    tab["omega"][1][1], tab["step_rise"][0][1] = 5.0, 0.3
    sig = SignalReference(2, 3, **tab)
    assert m.do_step(0.5, 0.25) == (MODEL_OK, "")
    assert [m.get(nm) for nm in names] == sig.values(0.75)
    m.set("phase[1,2]", math.nan)
    st, msg = m.initialize()
    assert st == MODEL_ERROR and "initialization failed: parameter phase[1,2] = nan is not " \
                                 "finite" in msg
    m.set("phase[1,2]", 0.3)
    m.set("step_rise[2,1]", 0.0)
    st, msg = m.initialize()
    assert st == MODEL_ERROR
    assert msg.strip() == ("initialization failed: parameters rejected: step_rise: expected "
                           "values > 0, got ((0.2, 0.3), (0.0, 0.5))")
    m.set("offset[2]", -math.inf)
    st, msg = m.initialize()
    assert st == MODEL_ERROR and "parameter offset[2] = -inf is not finite" in msg

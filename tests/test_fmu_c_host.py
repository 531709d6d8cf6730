"""The FMUs outside this project's environment: a C host (no LD_PRELOAD: the FMU's export library
loads libpython itself) and fresh virtual environments with numpy only (no pythonfmu, no
project) or with nothing at all (the FMU says what is missing)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest
from _fmu_support import built_fmus, run_scenario

pytestmark = pytest.mark.fmu
C_SRC = Path(__file__).resolve().parent / "c_host" / "fmi2_host.c"
ARM_IN = ["q[1]", "q[2]", "dq[1]", "dq[2]", "q_ref[1]", "q_ref[2]", "dq_ref[1]", "dq_ref[2]",
          "ddq_ref[1]", "ddq_ref[2]"]
IN_VALUES = [1.0, 0.3, -0.2, 0.1, 0.8, 0.6, 0.5, -0.4, -0.7, -0.6]


def _extract(name: str, dest: Path) -> tuple[Path, str, dict[str, int]]:
    d = dest / name
    with zipfile.ZipFile(built_fmus() / f"{name}.fmu") as zf:
        zf.extractall(d)
    md = ET.parse(d / "modelDescription.xml").getroot()
    vr = {sv.get("name"): int(sv.get("valueReference")) for sv in md.find("ModelVariables")}
    return d, md.get("guid"), vr


@pytest.fixture(scope="module")
def c_host(tmp_path_factory) -> Path:
    gcc = shutil.which("gcc")
    assert gcc, "gcc is needed for the C host test"
    import fmpy

    inc = Path(fmpy.__file__).parent / "c-code"
    exe = tmp_path_factory.mktemp("c_host") / "fmi2_host"
    subprocess.run([gcc, "-O2", "-std=c99", "-Wall", "-Werror", f"-I{inc}", str(C_SRC), "-ldl",
                    "-o", str(exe)], check=True, capture_output=True, text=True)
    return exe


@pytest.fixture(scope="module")
def clean_venv(tmp_path_factory) -> Path:
    """A fresh venv with numpy only (pip from the local index)."""
    d = tmp_path_factory.mktemp("clean_venv") / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(d)], check=True)
    py = d / "bin" / "python"
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q",
                    "numpy"], check=True, capture_output=True, text=True, timeout=600)
    return d


def _site_packages(venv: Path) -> Path:
    return next((venv / "lib").glob("python3*/site-packages"))


def _run_c_host(exe: Path, d: Path, name: str, guid: str, steps: int, ins: list[str],
                outs: list[int], pythonpath: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items()
           if not k.startswith("PYTHON") and k != "LD_PRELOAD"}
    env.update(PYTHONPATH=str(pythonpath), PYTHONNOUSERSITE="1")
    return subprocess.run([str(exe), str(d), name, guid, str(steps), "0.001", *ins, "--",
                           *map(str, outs)], capture_output=True, text=True, env=env,
                          timeout=300)


def test_c_host_runs_controller_for_one_second(c_host, clean_venv, tmp_path):
    d, guid, vr = _extract("IT2AFSTC", tmp_path)
    ins = [f"{vr[n]}={v!r}" for n, v in zip(ARM_IN, IN_VALUES)]
    outs = [vr["u[1]"], vr["u[2]"], vr["s[1]"], vr["gain_a[1]"]]
    proc = _run_c_host(c_host, d, "IT2AFSTC", guid, 1000, ins, outs, _site_packages(clean_venv))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "STEPS 1000" in proc.stdout
    got = [float(ln.split()[2]) for ln in proc.stdout.splitlines() if ln.startswith("OUT ")]
    # the same run under fmpy in this environment gives the same numbers
    ref = run_scenario("const", "IT2AFSTC", "1000", *ins, *map(str, outs))
    assert ref["status"] == 0
    assert got == ref["outputs"]


@pytest.fixture(scope="module")
def empty_venv(tmp_path_factory) -> Path:
    """A fresh venv without any package (no numpy)."""
    d = tmp_path_factory.mktemp("empty_venv") / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(d)], check=True)
    return d


NO_NUMPY_HOST = r'''
import ctypes, json, sys
from ctypes import CFUNCTYPE, POINTER, Structure, c_char_p, c_int, c_void_p
d, name, guid = sys.argv[1:4]
LOGGER = CFUNCTYPE(None, c_void_p, c_char_p, c_int, c_char_p, c_char_p)
class CB(Structure):
    _fields_ = [("logger", LOGGER), ("allocateMemory", c_void_p), ("freeMemory", c_void_p),
                ("stepFinished", c_void_p), ("componentEnvironment", c_void_p)]
msgs = []
cb = CB(LOGGER(lambda e, i, s, c, m: msgs.append([s, m.decode()])), None, None, None, None)
lib = ctypes.CDLL(f"{d}/binaries/linux64/{name}.so")
lib.fmi2Instantiate.restype = c_void_p
lib.fmi2Instantiate.argtypes = [c_char_p, c_int, c_char_p, c_char_p, POINTER(CB), c_int, c_int]
c = lib.fmi2Instantiate(b"nonumpy", 1, guid.encode(), f"file://{d}/resources".encode(),
                        ctypes.byref(cb), 0, 0)
bad = lib.fmi2Instantiate(b"baduri", 1, guid.encode(), b"http://example.org/resources",
                          ctypes.byref(cb), 0, 0)
print("RESULT " + json.dumps({"null": c is None, "bad_null": bad is None, "messages": msgs}))
'''


def test_missing_numpy_is_reported_by_instantiate(empty_venv, tmp_path):
    d, guid, _ = _extract("TwoLinkArm", tmp_path)
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    proc = subprocess.run([str(empty_venv / "bin" / "python"), "-c", NO_NUMPY_HOST, str(d),
                           "TwoLinkArm", guid], capture_output=True, text=True, env=env,
                          cwd=str(tmp_path), timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr  # no crash, no abort at exit
    import json

    r = json.loads(proc.stdout.split("RESULT ", 1)[1])
    assert r["null"] and r["bad_null"], r
    (status, msg), (status2, msg2) = r["messages"]
    assert status == 3 and status2 == 3, r  # fmi2Error, on the logger
    assert "No module named 'numpy'" in msg and "needs numpy" in msg, msg
    assert "Python 3." in msg and "the host process's CPython" in msg, msg  # which interpreter
    assert "http://example.org/resources" in msg2 and "file:" in msg2, msg2
    assert "No module named 'numpy'" in proc.stderr  # and on stderr


def test_c_host_reports_discard(c_host, clean_venv, tmp_path):
    d, guid, vr = _extract("TwoLinkArm", tmp_path)
    proc = _run_c_host(c_host, d, "TwoLinkArm", guid, 10, [f"{vr['u[1]']}=nan"], [vr["q[1]"]],
                       _site_packages(clean_venv))
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "STEPS 0" in proc.stdout
    assert "input u[1] = nan is not finite" in proc.stdout  # through the FMI logger


CTYPES_HOST = r'''
import ctypes, json, os, sys
from ctypes import (CFUNCTYPE, POINTER, Structure, c_char_p, c_double, c_int, c_size_t,
                    c_uint, c_void_p)
d, name, guid = sys.argv[1:4]
try:
    import pythonfmu  # noqa: F401
    has_pythonfmu = True
except ImportError:
    has_pythonfmu = False
try:
    import fmu_controller  # noqa: F401
    has_project = True
except ImportError:
    has_project = False
LOGGER = CFUNCTYPE(None, c_void_p, c_char_p, c_int, c_char_p, c_char_p)
ALLOC = CFUNCTYPE(c_void_p, c_size_t, c_size_t)
FREE = CFUNCTYPE(None, c_void_p)
class CB(Structure):
    _fields_ = [("logger", LOGGER), ("allocateMemory", ALLOC), ("freeMemory", FREE),
                ("stepFinished", c_void_p), ("componentEnvironment", c_void_p)]
msgs = []
libc = ctypes.CDLL(None)
libc.calloc.restype = c_void_p
libc.calloc.argtypes = [c_size_t, c_size_t]
libc.free.argtypes = [c_void_p]
cb = CB(LOGGER(lambda e, i, s, c, m: msgs.append(m.decode())),
        ALLOC(lambda n, s: libc.calloc(n, s)), FREE(lambda p: libc.free(p)), None, None)
lib = ctypes.CDLL(f"{d}/binaries/linux64/{name}.so")
lib.fmi2Instantiate.restype = c_void_p
lib.fmi2Instantiate.argtypes = [c_char_p, c_int, c_char_p, c_char_p, POINTER(CB), c_int, c_int]
c = lib.fmi2Instantiate(b"clean", 1, guid.encode(), f"file://{d}/resources".encode(),
                        ctypes.byref(cb), 0, 1)
assert c, msgs
for f in ("fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode",
          "fmi2DoStep", "fmi2GetReal", "fmi2SetReal", "fmi2Terminate"):
    getattr(lib, f).restype = c_int
lib.fmi2FreeInstance.argtypes = [c_void_p]
lib.fmi2SetupExperiment.argtypes = [c_void_p, c_int, c_double, c_double, c_int, c_double]
lib.fmi2EnterInitializationMode.argtypes = [c_void_p]
lib.fmi2ExitInitializationMode.argtypes = [c_void_p]
lib.fmi2DoStep.argtypes = [c_void_p, c_double, c_double, c_int]
lib.fmi2GetReal.argtypes = [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_double)]
st = [lib.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), lib.fmi2EnterInitializationMode(c),
      lib.fmi2ExitInitializationMode(c)]
for k in range(200):
    st.append(lib.fmi2DoStep(c, k * 1e-3, 1e-3, 1))
vrs = (c_uint * 2)(0, 1)
vals = (c_double * 2)()
st.append(lib.fmi2GetReal(c, vrs, 2, vals))
lib.fmi2Terminate.argtypes = [c_void_p]
lib.fmi2Terminate(c)
lib.fmi2FreeInstance(c)
mods = sorted(m for m in sys.modules if m.startswith(name + "_"))
print("RESULT " + json.dumps({"statuses": sorted(set(st)), "values": list(vals),
      "has_pythonfmu": has_pythonfmu, "has_project": has_project, "modules": mods,
      "pythonfmu_file": sys.modules["pythonfmu"].__file__, "messages": msgs}))
# a normal exit: the FMU's export library leaves the host's interpreter alone
'''


@pytest.mark.parametrize("name", ["TwoLinkArm", "IT2AFSTC"])
def test_fmu_runs_in_clean_venv_with_numpy_only(clean_venv, tmp_path, name):
    d, guid, _ = _extract(name, tmp_path)
    py = clean_venv / "bin" / "python"
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    proc = subprocess.run([str(py), "-c", CTYPES_HOST, str(d), name, guid],
                          capture_output=True, text=True, env=env, cwd=str(tmp_path),
                          timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    import json

    r = json.loads(proc.stdout.split("RESULT ", 1)[1])
    assert not r["has_pythonfmu"] and not r["has_project"], r  # the venv has numpy only
    assert r["statuses"] == [0], r
    assert r["pythonfmu_file"].startswith(str(d / "resources")), r  # the FMU's own copy
    assert any(m.endswith("_slave") for m in r["modules"]), r


"""The project's export library for Python slaves (fmu_export/c/fmi2_python_slave.c): how it is
linked, and what it does with bad calls (each in a subprocess host)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from _fmu_support import built_fmus

from fmu_export.python_export_library import compile_export_library, libpython_path

pytestmark = pytest.mark.fmu


def _so(name: str, tmp_path):
    with zipfile.ZipFile(built_fmus() / f"{name}.fmu") as zf:
        zf.extractall(tmp_path / name)
    return tmp_path / name


def test_library_needs_no_libpython_at_load_time(tmp_path):
    d = _so("IT2AFSTC", tmp_path)
    lib = d / "binaries" / "linux64" / "IT2AFSTC.so"
    nm = shutil.which("nm")
    assert nm, "binutils' nm is needed"
    und = subprocess.run([nm, "-D", "--undefined-only", str(lib)], capture_output=True,
                         text=True, check=True).stdout.split()
    assert not [s for s in und if s.startswith(("Py", "_Py"))], und  # all through dlsym
    needed = subprocess.run(["readelf", "-d", str(lib)], capture_output=True, text=True,
                            check=True).stdout
    assert "libpython" not in needed, needed
    # the build interpreter's libpython is recorded for hosts without Python
    path, soname = libpython_path()
    assert path and path.encode() in lib.read_bytes()
    assert soname.encode() in lib.read_bytes()


@pytest.mark.parametrize("bad", ["", "1abc", "a-b", "x" * 65, "a b", 'a"b'])
def test_compile_rejects_bad_model_identifiers(bad, tmp_path):
    with pytest.raises(ValueError, match="model identifier"):
        compile_export_library(bad, tmp_path)
    assert not (tmp_path / "binaries").exists()  # nothing written


def test_compile_is_reproducible(tmp_path):
    a = compile_export_library("Some_Model1", tmp_path / "a").read_bytes()
    b = compile_export_library("Some_Model1", tmp_path / "b").read_bytes()
    assert a == b


HOST = r'''
import ctypes, json, sys
from ctypes import (CFUNCTYPE, POINTER, Structure, byref, c_char_p, c_double, c_int, c_size_t,
                    c_uint, c_void_p)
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
for f in ("fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode",
          "fmi2DoStep", "fmi2GetReal", "fmi2Terminate", "fmi2DeSerializeFMUstate",
          "fmi2SetFMUstate", "fmi2GetFMUstate", "fmi2SerializedFMUstateSize", "fmi2FreeFMUstate",
          "fmi2SerializeFMUstate", "fmi2Reset", "fmi2GetRealStatus"):
    getattr(lib, f).restype = c_int
lib.fmi2SetupExperiment.argtypes = [c_void_p, c_int, c_double, c_double, c_int, c_double]
lib.fmi2DoStep.argtypes = [c_void_p, c_double, c_double, c_int]
lib.fmi2GetReal.argtypes = [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_double)]
lib.fmi2DeSerializeFMUstate.argtypes = [c_void_p, c_char_p, c_size_t, POINTER(c_void_p)]
lib.fmi2SetFMUstate.argtypes = [c_void_p, c_void_p]
lib.fmi2GetFMUstate.argtypes = [c_void_p, POINTER(c_void_p)]
lib.fmi2FreeFMUstate.argtypes = [c_void_p, POINTER(c_void_p)]
lib.fmi2SerializedFMUstateSize.argtypes = [c_void_p, c_void_p, POINTER(c_size_t)]
lib.fmi2SerializeFMUstate.argtypes = [c_void_p, c_void_p, c_char_p, c_size_t]
lib.fmi2GetRealStatus.argtypes = [c_void_p, c_int, POINTER(c_double)]
for f in ("fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate",
          "fmi2Reset"):
    getattr(lib, f).argtypes = [c_void_p]
lib.fmi2FreeInstance.argtypes = [c_void_p]
uri = f"file://{d}/resources".encode()
out = {}
out["wrong_guid_null"] = lib.fmi2Instantiate(b"g", 1, b"{not-this}", uri, byref(cb), 0, 0) is None
me = lib.fmi2Instantiate(b"m", 0, guid.encode(), uri, byref(cb), 0, 0)
out["model_exchange_null"] = me is None
c = lib.fmi2Instantiate(b"inst", 1, guid.encode(), uri, byref(cb), 0, 0)
st = [lib.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), lib.fmi2EnterInitializationMode(c),
      lib.fmi2ExitInitializationMode(c)]
st += [lib.fmi2DoStep(c, k * 1e-3, 1e-3, 1) for k in range(5)]
out["statuses"] = st
import xml.etree.ElementTree as ET
vr = {v.get("name"): int(v.get("valueReference"))
      for v in ET.parse(f"{d}/modelDescription.xml").getroot().iter("ScalarVariable")}
vals = (c_double * 2)()
vrs = (c_uint * 2)(vr["q[1]"], vr["q[2]"])
out["get"] = lib.fmi2GetReal(c, vrs, 2, vals)
out["get_null"] = lib.fmi2GetReal(c, None, 2, vals)
# a garbage serialised state: refused (FmiCallError) -> fmi2Error, the instance lives on
s = c_void_p()
out["deser_garbage"] = lib.fmi2DeSerializeFMUstate(c, b"{not json", 9, byref(s))
out["foreign_state"] = lib.fmi2SetFMUstate(c, ctypes.cast(vals, c_void_p))
# a real state round trip through bytes
g = c_void_p()
out["get_state"] = lib.fmi2GetFMUstate(c, byref(g))
size = c_size_t()
out["size"] = lib.fmi2SerializedFMUstateSize(c, g, byref(size))
buf = ctypes.create_string_buffer(size.value)
out["serialize"] = lib.fmi2SerializeFMUstate(c, g, buf, size.value)
out["serialize_short"] = lib.fmi2SerializeFMUstate(c, g, buf, size.value - 1)
out["json"] = json.loads(buf.raw)["phase"]
after = (c_double * 2)()
out["step_after_errors"] = lib.fmi2DoStep(c, 5e-3, 1e-3, 1)
t = c_double()
out["last_time"] = [lib.fmi2GetRealStatus(c, 2, byref(t)), t.value]  # fmi2LastSuccessfulTime
s2 = c_void_p()
out["deser"] = lib.fmi2DeSerializeFMUstate(c, buf.raw, size.value, byref(s2))
out["set_state"] = lib.fmi2SetFMUstate(c, s2)
out["get_again"] = lib.fmi2GetReal(c, vrs, 2, after)
out["restored"] = list(after) == list(vals) and vals[0] != 0.0
out["free_states"] = [lib.fmi2FreeFMUstate(c, byref(g)), lib.fmi2FreeFMUstate(c, byref(s2))]
out["reset"] = lib.fmi2Reset(c)
lib.fmi2Terminate(c)
lib.fmi2FreeInstance(c)
out["messages"] = msgs
print("RESULT " + json.dumps(out))
'''


def test_bad_calls_become_fmi_errors_with_messages_and_the_instance_lives_on(tmp_path):
    d = _so("TwoLinkArm", tmp_path)
    import xml.etree.ElementTree as ET

    guid = ET.parse(d / "modelDescription.xml").getroot().get("guid")
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    proc = subprocess.run([sys.executable, "-c", HOST, str(d), "TwoLinkArm", guid],
                          capture_output=True, text=True, env=env, cwd=str(tmp_path),
                          timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    r = json.loads(proc.stdout.split("RESULT ", 1)[1])
    text = "\n".join(m for _, m in r["messages"])
    assert r["wrong_guid_null"] and "does not match this FMU's GUID" in text, text
    assert r["model_exchange_null"] and "model exchange is not supported" in text, text
    assert r["statuses"] == [0] * 8, r
    assert r["get"] == 0 and r["get_null"] == 3, r
    assert "vr or value is NULL" in text
    assert r["deser_garbage"] == 3 and "_fmu_state_from_bytes" in text and \
        "JSONDecodeError" in text, text
    assert r["foreign_state"] == 3 and "is not an FMU state of this FMU" in text, text
    assert (r["get_state"], r["size"], r["serialize"]) == (0, 0, 0), r
    assert r["serialize_short"] == 3 and "the state needs" in text, text
    assert r["json"] == "running"
    assert r["step_after_errors"] == 0, r  # failed calls did not break the instance
    assert r["last_time"][0] == 0 and abs(r["last_time"][1] - 6e-3) < 1e-15, r
    assert (r["deser"], r["set_state"], r["get_again"]) == (0, 0, 0), r
    assert r["restored"], r
    assert r["free_states"] == [0, 0] and r["reset"] == 0, r
    assert all(status == 3 for status, _ in r["messages"]), r["messages"]  # all errors
    # the adapter refused the bytes (FmiCallError): one line on stderr too, no traceback
    assert "TwoLinkArm [inst]: fmi2DeSerializeFMUstate (TwoLinkArm._fmu_state_from_bytes) " \
        "failed: deserializing the FMU state refused: 9 bytes that are not a serialized state " \
        "(JSONDecodeError: " in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr


def test_another_python_minor_version_is_refused_with_a_message(tmp_path):
    """A library built for CPython 3.(m+1) loaded by this 3.m interpreter is refused at
    fmi2Instantiate, naming both versions (the check a host of another minor version meets)."""
    from fmu_export.python_export_library import compile_export_library

    d = _so("Reference", tmp_path)
    other = f"{sys.version_info.major}.{sys.version_info.minor + 1}"
    compile_export_library("Reference", d, python_version=other)
    script = HOST.split("out = {}")[0] + (
        "c = lib.fmi2Instantiate(b'v', 1, b'x', uri, byref(cb), 0, 0)\n"
        "print('RESULT ' + json.dumps({'null': c is None, 'messages': msgs}))\n")
    proc = subprocess.run([sys.executable, "-c", script, str(d), "Reference", "x"],
                          capture_output=True, text=True, cwd=str(tmp_path), timeout=60)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    r = json.loads(proc.stdout.split("RESULT ", 1)[1])
    assert r["null"], r
    [(status, msg)] = r["messages"]
    here = f"{sys.version_info.major}.{sys.version_info.minor}"
    assert status == 3 and f"built for CPython {other}" in msg, msg
    assert f"the host process's CPython is Python {here}" in msg, msg


def test_build_without_gcc_fails_cleanly_and_writes_no_fmu(tmp_path):
    from _fmu_support import ROOT

    empty = tmp_path / "bin"
    empty.mkdir()
    env = dict(os.environ, PATH=str(empty))
    proc = subprocess.run([sys.executable, str(ROOT / "build_fmus.py"), "--only", "Reference",
                           "--out", str(tmp_path / "out")], capture_output=True, text=True,
                          env=env, cwd=str(ROOT), timeout=300)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert proc.stderr.strip() == ("build_fmus.py: error: gcc is needed to compile the FMU's "
                                   "export library (not on PATH)"), proc.stderr
    assert not list((tmp_path / "out").glob("*.fmu*"))


UNEXPECTED = r'''
import ctypes, json, sys
from ctypes import CFUNCTYPE, POINTER, Structure, byref, c_char_p, c_int, c_size_t, c_uint, c_void_p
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
lib.fmi2GetBoolean.argtypes = [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_int)]
lib.fmi2GetReal.argtypes = [c_void_p, POINTER(c_uint), c_size_t, POINTER(ctypes.c_double)]
c = lib.fmi2Instantiate(b"inst", 1, guid.encode(), f"file://{d}/resources".encode(), byref(cb),
                        0, 0)
vr, b, x = (c_uint * 1)(0), (c_int * 1)(), (ctypes.c_double * 1)()
out = {"bool": lib.fmi2GetBoolean(c, vr, 1, b), "real": lib.fmi2GetReal(c, vr, 1, x),
       "messages": msgs}
print("RESULT " + json.dumps(out))
'''


def test_an_unexpected_exception_is_an_error_with_its_traceback_on_stderr(tmp_path):
    """Only the adapter's FmiCallError is reported without a traceback: any other exception
    (here a slave whose get_boolean divides by zero) keeps its type on the logger and its
    traceback on stderr, and the instance still answers the next call."""
    import xml.etree.ElementTree as ET

    d = _so("TwoLinkArm", tmp_path)
    res = d / "resources"
    module = (res / "slavemodule.txt").read_text().split()[0]
    with open(res / f"{module}.py", "a") as f:
        f.write("\nTwoLinkArm.get_boolean = lambda self, vrs: [1 / 0]\n")
    guid = ET.parse(d / "modelDescription.xml").getroot().get("guid")
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    proc = subprocess.run([sys.executable, "-c", UNEXPECTED, str(d), "TwoLinkArm", guid],
                          capture_output=True, text=True, env=env, cwd=str(tmp_path),
                          timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    r = json.loads(proc.stdout.split("RESULT ", 1)[1])
    assert (r["bool"], r["real"]) == (3, 0), r
    assert r["messages"] == [[3, "fmi2GetBoolean (TwoLinkArm.get_boolean) failed: "
                                 "ZeroDivisionError: division by zero"]], r
    assert "Traceback (most recent call last)" in proc.stderr, proc.stderr


CYCLES_SRC = Path(__file__).resolve().parent / "c_host" / "xlib_state_cycles_host.c"


def _python_env() -> dict[str, str]:
    """The environment of a host without Python: the FMU loads libpython itself and finds
    numpy through PYTHONPATH (this interpreter's site-packages)."""
    import sysconfig

    env = {k: v for k, v in os.environ.items()
           if not k.startswith("PYTHON") and k != "LD_PRELOAD"}
    env.update(PYTHONHOME=sys.base_prefix, PYTHONNOUSERSITE="1",
               PYTHONPATH=os.pathsep.join(dict.fromkeys(
                   [sysconfig.get_paths()["purelib"], *(p for p in sys.path if
                                                       p.endswith("site-packages"))])))
    return env


def test_free_instance_frees_the_states_the_host_did_not(tmp_path):
    """200 instantiate / initialize / step / 10 x fmi2GetFMUstate / free cycles in a C host that
    never frees a state: fmi2FreeInstance gives back every block the library took through the
    host's allocateMemory (0 live after each free; before the fix every state stayed, 2,000 of
    2,000) and the Python side of the states too (RSS grew by 4.6 kB per state before: 9 MB
    here; now it stays within a third of that)."""
    import xml.etree.ElementTree as ET

    import fmpy

    gcc = shutil.which("gcc")
    assert gcc, "gcc is needed for the C host"
    exe = tmp_path / "cycles"
    subprocess.run([gcc, "-O2", "-std=c99", "-Wall", "-Wextra", "-Werror",
                    f"-I{Path(fmpy.__file__).parent / 'c-code'}", str(CYCLES_SRC), "-ldl",
                    "-o", str(exe)], check=True, capture_output=True, text=True)
    d = _so("TwoLinkArm", tmp_path)
    guid = ET.parse(d / "modelDescription.xml").getroot().get("guid")
    cycles, states = 200, 10
    proc = subprocess.run([str(exe), str(d / "binaries" / "linux64" / "TwoLinkArm.so"),
                           (d / "resources").as_uri(), guid, str(cycles), str(states)],
                          capture_output=True, text=True, env=_python_env(), timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    out = dict(ln.split(" ", 1) for ln in proc.stdout.splitlines())
    assert out["DONE"] == str(cycles), proc.stdout
    assert out["LIVE"] == "0", proc.stdout  # every host block freed by fmi2FreeInstance
    warm, end = map(int, out["RSS"].split())
    leaked_before = 4.6 * cycles * states * 0.9  # kB, measured with the old library
    assert end - warm < leaked_before / 3, proc.stdout


STATES = HOST.split("out = {}")[0] + r'''
out = {}
out["null_guid"] = lib.fmi2Instantiate(b"n", 1, None, uri, byref(cb), 0, 0) is None
c = lib.fmi2Instantiate(b"inst", 1, guid.encode(), uri, byref(cb), 0, 0)
lib.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0)
lib.fmi2EnterInitializationMode(c)
lib.fmi2ExitInitializationMode(c)
out["step"] = lib.fmi2DoStep(c, 0.0, 1e-3, 1)
g = c_void_p()
lib.fmi2GetFMUstate(c, byref(g))
size = c_size_t()
lib.fmi2SerializedFMUstateSize(c, g, byref(size))
big = ctypes.create_string_buffer(b"\xff" * (size.value + 100), size.value + 100)
out["serialize_larger"] = lib.fmi2SerializeFMUstate(c, g, big, size.value + 100)
out["tail_zeroed"] = big.raw[size.value:] == bytes(100)
s2 = c_void_p()
out["deser_larger"] = lib.fmi2DeSerializeFMUstate(c, big.raw, size.value + 100, byref(s2))
out["set_larger"] = lib.fmi2SetFMUstate(c, s2)
lib.fmi2FreeInstance(c)  # g and s2 freed by the instance
out["messages"] = msgs
print("RESULT " + json.dumps(out))
'''


def test_null_guid_is_refused_and_a_larger_serialize_buffer_accepted(tmp_path):
    """fmuGUID = NULL: no instance, a message (as the native FMUs); fmi2SerializeFMUstate with a
    buffer larger than fmi2SerializedFMUstateSize (FMI 2.0 allows it) fills the state and zeroes
    the rest, and that whole buffer deserializes back into a state."""
    import xml.etree.ElementTree as ET

    d = _so("TwoLinkArm", tmp_path)
    guid = ET.parse(d / "modelDescription.xml").getroot().get("guid")
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    proc = subprocess.run([sys.executable, "-c", STATES, str(d), "TwoLinkArm", guid],
                          capture_output=True, text=True, env=env, cwd=str(tmp_path),
                          timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    r = json.loads(proc.stdout.split("RESULT ", 1)[1])
    assert r["null_guid"], r
    assert r["messages"][0] == [3, "fmi2Instantiate: fmuGUID is NULL; give the guid of "
                                   "TwoLinkArm's modelDescription.xml"], r
    assert r["step"] == 0, r
    assert (r["serialize_larger"], r["tail_zeroed"]) == (0, True), r
    assert (r["deser_larger"], r["set_larger"]) == (0, 0), r
    assert len(r["messages"]) == 1, r


FUZZ_SRC = Path(__file__).resolve().parent / "c_host" / "xlib_fuzz_host.c"


def test_random_call_sequences_under_asan_keep_the_oracle(tmp_path, seed=1):
    """3,000 random FMI 2.0 calls (fixed seed) from a C host compiled together with the export
    library under ASan and UBSan, against TwoLinkArm: the life cycle in and out of order,
    non-finite and huge values, wrong references and types, NULL arrays, every status kind,
    states got, set, left unfreed, serialized into short and larger buffers, deserialized from
    true, truncated, damaged and random bytes. No sanitizer report, every status valid, every
    fmi2OK step with finite outputs, every host block given back at fmi2FreeInstance, the
    library's own serialized states accepted (xlib_fuzz_host.c says how)."""
    import xml.etree.ElementTree as ET

    import fmpy

    from fmu_export.python_export_library import HEADER, SOURCES

    gcc = shutil.which("gcc")
    assert gcc, "gcc is needed for the fuzz host"
    lib, soname = libpython_path()
    version = f"{sys.version_info.major}.{sys.version_info.minor}"
    exe = tmp_path / "fuzz"
    subprocess.run([gcc, "-std=c99", "-O1", "-g", "-fsanitize=address,undefined",
                    "-fno-sanitize-recover=undefined", "-fno-omit-frame-pointer", "-Wall",
                    "-Wextra", "-Werror", f"-I{Path(fmpy.__file__).parent / 'c-code'}",
                    f"-I{HEADER.parent}", '-DPYSLAVE_CLASS="TwoLinkArm"',
                    f'-DPYSLAVE_LIBPYTHON="{lib}"', f'-DPYSLAVE_SONAME="{soname}"',
                    f'-DPYSLAVE_PY_VERSION="{version}"', str(FUZZ_SRC),
                    *map(str, SOURCES), "-ldl", "-lm", "-o", str(exe)],
                   check=True, capture_output=True, text=True)
    d = _so("TwoLinkArm", tmp_path)
    root = ET.parse(d / "modelDescription.xml").getroot()
    svs = list(root.find("ModelVariables"))

    def reals(causality: str) -> str:
        return ",".join(v.get("valueReference") for v in svs
                        if v.get("causality") == causality and v.find("Real") is not None)

    env = dict(_python_env(), ASAN_OPTIONS="detect_leaks=0:abort_on_error=0:exitcode=101")
    proc = subprocess.run([str(exe), (d / "resources").as_uri(), root.get("guid"), str(seed),
                           "3000", str(len(svs)), reals("input"), reals("output")],
                          capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "VIOLATION" not in proc.stdout and "runtime error" not in proc.stderr, proc.stdout
    last = proc.stdout.split()
    counts = dict(zip(last[-10::2], map(int, last[-9::2])))
    assert counts["CALLS"] == 3000, proc.stdout
    # the sequences reach every kind of answer, and running instances
    assert min(counts["OK"], counts["DISCARD"], counts["ERROR"]) > 0, counts
    assert counts["STEPS_OK"] > 10, counts


FORGED = HOST.split("out = {}")[0] + r'''
import re
out = {}
c = lib.fmi2Instantiate(b"inst", 1, guid.encode(), uri, byref(cb), 0, 0)
lib.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0)
lib.fmi2EnterInitializationMode(c)
lib.fmi2ExitInitializationMode(c)
for k in range(3):
    lib.fmi2DoStep(c, k * 1e-3, 1e-3, 1)
g = c_void_p()
lib.fmi2GetFMUstate(c, byref(g))
size = c_size_t()
lib.fmi2SerializedFMUstateSize(c, g, byref(size))
buf = ctypes.create_string_buffer(size.value)
lib.fmi2SerializeFMUstate(c, g, buf, size.value)
text = buf.raw.decode()
FORGERIES = {"output_list": ('"dq[2]": ', "[]"), "output_nan": ('"q[1]": ', "NaN"),
             "output_text": ('"dq[1]": ', '"x"'), "parameter_inf": ('"m1": ', "Infinity"),
             "boolean_number": ('"disturbance": ', "1"), "start_nan": ('"start_time": ', "NaN"),
             "failed_number": ('"failed": ', "5"), "input_nan": ('"u[1]": ', "NaN")}
for label, (key, value) in FORGERIES.items():
    forged = re.sub(re.escape(key) + r'[^,}]+', key + value, text, count=1)
    assert forged != text, label
    s = c_void_p()
    msgs.clear()
    de = lib.fmi2DeSerializeFMUstate(c, forged.encode(), len(forged), byref(s))
    st = lib.fmi2SetFMUstate(c, s)
    q = (c_double * 1)()
    lib.fmi2GetReal(c, (c_uint * 1)(vr["q[1]"]), 1, q)
    out[label] = {"deserialize": de, "set": st, "q1": q[0], "messages": [m for _, m in msgs]}
    lib.fmi2FreeFMUstate(c, byref(s))
out["step_after"] = lib.fmi2DoStep(c, 3e-3, 1e-3, 1)
lib.fmi2FreeInstance(c)
# before initialization a parameter and the outputs computed from it are the host's (judged
# at exitInitializationMode, as in the native FMUs: q0[2] = -inf gives q[2] = -inf there)
c = lib.fmi2Instantiate(b"early", 1, guid.encode(), uri, byref(cb), 0, 0)
g = c_void_p()
lib.fmi2GetFMUstate(c, byref(g))
lib.fmi2SerializedFMUstateSize(c, g, byref(size))
buf = ctypes.create_string_buffer(size.value)
lib.fmi2SerializeFMUstate(c, g, buf, size.value)
text = buf.raw.decode()
for label, key in (("early_output_inf", '"q[2]": '), ("early_parameter_inf", '"m1": ')):
    forged = re.sub(re.escape(key) + r'[^,}]+', key + "Infinity", text, count=1)
    s = c_void_p()
    de = lib.fmi2DeSerializeFMUstate(c, forged.encode(), len(forged), byref(s))
    out[label] = [de, lib.fmi2SetFMUstate(c, s)]
lib.fmi2FreeInstance(c)
print("RESULT " + json.dumps(out))
'''.replace("out = {}\n", "out = {}\nimport xml.etree.ElementTree as ET\nvr = {v.get('name'): "
            "int(v.get('valueReference')) for v in ET.parse(f'{d}/modelDescription.xml')"
            ".getroot().iter('ScalarVariable')}\n", 1)


ERROR = 3


def test_forged_states_with_wrong_types_or_non_finite_values_are_refused(tmp_path):
    """Found by tests/fuzz/fuzz_xlib.c: a serialized state whose output dq[2] was forged into
    `[]` set with fmi2OK and then read NaN with fmi2OK (a wrong JSON type became NaN). A set
    state's values must have their variable's type; in a running state that has not failed
    every output and parameter is finite; the start time finite, `failed` null or a message:
    else fmi2Error naming the value, the instance unchanged. An input is the host's (any Real,
    judged by the next step), and so, before initialization, are the parameters and the
    outputs computed from them (as the native FMUs): those NaN and inf set."""
    import xml.etree.ElementTree as ET

    d = _so("TwoLinkArm", tmp_path)
    guid = ET.parse(d / "modelDescription.xml").getroot().get("guid")
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    proc = subprocess.run([sys.executable, "-c", FORGED, str(d), "TwoLinkArm", guid],
                          capture_output=True, text=True, env=env, cwd=str(tmp_path),
                          timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    r = json.loads(proc.stdout.split("RESULT ", 1)[1])
    words = {"output_list": "dq[2] = [] is not a Real value",
             "output_nan": "q[1] = nan is not finite in a state that has not failed",
             "output_text": "dq[1] = 'x' is not a Real value",
             "parameter_inf": "m1 = inf is not finite",
             "boolean_number": "disturbance = 1 is not a Boolean value",
             "start_nan": "start_time = nan is not a finite number",
             "failed_number": "failed = 5 is neither null nor a message"}
    q1 = r["input_nan"]["q1"]
    for label, text in words.items():
        case = r[label]
        assert (case["deserialize"], case["set"]) == (0, ERROR), (label, case)
        assert case["q1"] == q1, (label, case)  # the instance kept its state
        [msg] = case["messages"]
        assert text in msg and "the instance keeps its state" in msg, (label, msg)
    assert (r["input_nan"]["deserialize"], r["input_nan"]["set"]) == (0, 0), r["input_nan"]
    assert r["step_after"] == 2, r  # the NaN input of the last set state: a discard
    assert r["early_output_inf"] == [0, 0], r
    assert r["early_parameter_inf"] == [0, 0], r

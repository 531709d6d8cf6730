"""The project's export library for Python slaves (fmu_export/c/fmi2_python_slave.c): how it is
linked, and what it does with bad calls (each in a subprocess host)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile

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

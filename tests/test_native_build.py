"""The native FMU build (fmu_export/native_build.py, ``build_fmus.py --native``) and the
behaviour of the shared C glue.

Every FMU is built for FMI 2.0 and 3.0 (``native/``, ``native-fmi3/``); its model description
equals the pythonfmu one variable by variable and is clean under ``fmpy validate``; the Linux
binaries need libc and libm only and export the FMI functions only, the Windows DLLs import
the C runtime and KERNEL32 only; the unzipped ``sources/`` plus the standard headers compile
into a binary that behaves exactly as the shipped one; the arm and the reference equal the
numpy models per step; the glue's behaviour (bad value references, state, reset, call order,
time snapping, latched failures) is checked in child processes (``_native_glue_cases.py``).
"""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest
from _fmu_support import EXAMPLE_TOML, GENERIC_NAME, built_fmus

pytestmark = pytest.mark.fmu

ROOT = Path(__file__).resolve().parents[1]
CASES = Path(__file__).resolve().parent / "_native_glue_cases.py"
NAMES = ("IT2AFSTC", "FSTC", "FSMC", "TwoLinkArm", "Reference", "Sensor")
PLANTS = ("TwoLinkArm", "Reference")  # per-step equivalence with numpy here; the Sensor's:
#                                        tests/test_sensor_kinds.py
SUBDIR = {2: "native", 3: "native-fmi3"}
PLATFORMS = {2: ("linux64", "win64"), 3: ("x86_64-linux", "x86_64-windows")}

try:  # the host tests' build (one per process), when present
    from _native_support import native_fmus as _shared_native
except ImportError:  # pragma: no cover
    _shared_native = None


def _build(args: list[str], timeout: float = 900.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "build_fmus.py"), *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def native() -> Path:
    if _shared_native is not None:
        return _shared_native()
    out = Path(tempfile.mkdtemp(prefix="native_build_test_"))
    proc = _build(["--native", "--fmi", "2,3", "--out", str(out)])
    assert proc.returncode == 0, proc.stderr
    return out


def fmu(native: Path, name: str, version: int) -> Path:
    return native / SUBDIR[version] / f"{name}.fmu"


def run_case(case: str, *args: str | Path, timeout: float = 600.0) -> None:
    proc = subprocess.run([sys.executable, str(CASES), case, *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0 and proc.stdout.strip().endswith("ok"), \
        f"{case} {args}: rc={proc.returncode}\n{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}"


# ----------------------------------------------------------------------------- build

@pytest.mark.parametrize("version", (2, 3))
@pytest.mark.parametrize("name", NAMES)
def test_archive_layout(native: Path, name: str, version: int) -> None:
    path = fmu(native, name, version)
    with zipfile.ZipFile(path) as z:
        infos = z.infolist()
        names = [i.filename for i in infos]
        md = ET.fromstring(z.read("modelDescription.xml"))
        shipped = {n[len("sources/"):] for n in names if n.startswith("sources/")}
        if version == 3:
            bd = ET.fromstring(z.read("sources/buildDescription.xml"))
    assert names == sorted(names)
    assert {i.date_time for i in infos} == {(1980, 1, 1, 0, 0, 0)}
    for plat in PLATFORMS[version]:
        suffix = ".dll" if "win" in plat else ".so"
        assert f"binaries/{plat}/{name}{suffix}" in names
    for must in ("model.h", "model_variables.h", "model_variables.c", "fmu_instance.c",
                 f"fmi{version}_glue.c"):
        assert must in shipped
    assert not any(n.startswith("fmi2Function") or n.startswith("fmi3Function")
                   for n in shipped)  # the standard headers come from the importer
    if version == 2:
        listed = {f.get("name") for f in md.iter("File")}
        assert md.get("guid") and md.find("CoSimulation").get(
            "canNotUseMemoryManagementFunctions") == "false"
    else:
        listed = {f.get("name") for f in bd.iter("SourceFile")}
        assert md.get("instantiationToken")
    assert listed == {f for f in shipped if f.endswith(".c")}
    if name in ("IT2AFSTC", "FSTC", "FSMC"):
        assert "controller_config.h" in shipped


def test_build_reproducible(native: Path, tmp_path: Path) -> None:
    proc = _build(["--native", "--only", "Reference", "--fmi", "2,3", "--out", str(tmp_path)])
    assert proc.returncode == 0, proc.stderr
    for v in (2, 3):
        assert (fmu(tmp_path, "Reference", v).read_bytes()
                == fmu(native, "Reference", v).read_bytes())


def test_bad_cli_input(tmp_path: Path) -> None:
    proc = _build(["--native", "--fmi", "4", "--out", str(tmp_path)])
    assert proc.returncode == 2 and "--fmi must be 2, 3 or 2,3" in proc.stderr
    assert not any(tmp_path.iterdir())


def _variables2(md: ET.Element) -> list[dict]:
    out = []
    for sv in md.iter("ScalarVariable"):
        typed = next(c for c in sv if c.tag in ("Real", "Integer", "Boolean", "String"))
        out.append({**sv.attrib, "type": typed.tag, **typed.attrib})
    return out


def _structure2(md: ET.Element) -> list:
    ms = md.find("ModelStructure")
    return [(g.tag, [u.attrib for u in g]) for g in ms]


def _read_md(path: Path) -> ET.Element:
    with zipfile.ZipFile(path) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


def _compare_fmi2(py: ET.Element, nat: ET.Element) -> None:
    assert _variables2(nat) == _variables2(py)
    assert _structure2(nat) == _structure2(py)
    for tag in ("DefaultExperiment", "UnitDefinitions", "LogCategories"):
        assert ET.tostring(nat.find(tag)) == ET.tostring(py.find(tag)), tag
    for key in ("modelName", "description", "author", "version", "license",
                "variableNamingConvention"):
        assert nat.get(key) == py.get(key), key
    pcs, ncs = py.find("CoSimulation"), nat.find("CoSimulation")
    assert ncs.get("modelIdentifier") == pcs.get("modelIdentifier")
    for key in ("canGetAndSetFMUstate", "canSerializeFMUstate",
                "canHandleVariableCommunicationStepSize", "needsExecutionTool"):
        assert ncs.get(key) == pcs.get(key), key
    assert nat.get("guid") != py.get("guid")
    build = nat.find("VendorAnnotations/Tool/Build")
    assert build.get("kind") == "native" and len(build.get("source_sha256")) == 64
    assert "gcc" in build.get("compilers") and "python" not in build.attrib


_TYPE3 = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}


def _compare_fmi3(py: ET.Element, nat: ET.Element) -> None:
    want = _variables2(py)
    got = [el for el in nat.find("ModelVariables") if el.get("name") != "time"]
    time = [el for el in nat.find("ModelVariables") if el.get("name") == "time"]
    assert len(time) == 1 and time[0].get("causality") == "independent"
    assert int(time[0].get("valueReference")) == len(want)
    assert len(got) == len(want)
    for w, g in zip(want, got):
        assert g.tag == _TYPE3[w["type"]]
        for key in ("name", "valueReference", "causality", "variability", "initial", "unit",
                    "min", "max", "description"):
            assert g.get(key) == w.get(key), (w["name"], key)
        start = g.find("Start").get("value") if g.tag == "String" and g.find("Start") is not None \
            else g.get("start")
        assert start == w.get("start"), w["name"]
    index_vr = {str(i + 1): w["valueReference"] for i, w in enumerate(want)}

    def as_vrs(deps: str | None) -> str | None:
        return None if deps is None else " ".join(index_vr[i] for i in deps.split())

    ms2 = py.find("ModelStructure")
    for group, tag in (("Outputs", "Output"), ("InitialUnknowns", "InitialUnknown")):
        exp = [(index_vr[u.get("index")], as_vrs(u.get("dependencies")))
               for u in (ms2.find(group) if ms2.find(group) is not None else [])]
        have = [(u.get("valueReference"), u.get("dependencies"))
                for u in nat.find("ModelStructure").iter(tag)]
        assert have == exp, group
    assert ET.tostring(nat.find("DefaultExperiment")) == ET.tostring(py.find("DefaultExperiment"))


@pytest.mark.parametrize("version", (2, 3))
@pytest.mark.parametrize("name", NAMES)
def test_model_description_is_the_pythonfmu_one(native: Path, name: str, version: int) -> None:
    py = _read_md(built_fmus() / f"{name}.fmu")
    nat = _read_md(fmu(native, name, version))
    (_compare_fmi2 if version == 2 else _compare_fmi3)(py, nat)


@pytest.mark.parametrize("version", (2, 3))
@pytest.mark.parametrize("name", NAMES)
def test_fmpy_validate(native: Path, name: str, version: int) -> None:
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmu(native, name, version))) == []


def test_config_build(tmp_path: Path) -> None:
    """``--native --config``: the example TOML's controller and its reference
    <Name>Reference (signal_reference_model.c), same variables as pythonfmu's; the reference
    publishes the pythonfmu reference's values bit for bit under fmpy (FMI 2.0 and 3.0)."""
    proc = _build(["--native", "--config", str(EXAMPLE_TOML), "--name", GENERIC_NAME,
                   "--fmi", "2,3", "--platforms", "linux64", "--out", str(tmp_path)])
    assert proc.returncode == 0, proc.stderr
    for name in (GENERIC_NAME, f"{GENERIC_NAME}Reference"):
        py = _read_md(built_fmus() / f"{name}.fmu")
        _compare_fmi2(py, _read_md(fmu(tmp_path, name, 2)))
        _compare_fmi3(py, _read_md(fmu(tmp_path, name, 3)))
    run_case("state", fmu(tmp_path, GENERIC_NAME, 2))
    ref = f"{GENERIC_NAME}Reference"
    proc = subprocess.run([sys.executable, str(CASES.parent / "_native_mirror_cases.py"),
                           "reference", str(built_fmus() / f"{ref}.fmu"),
                           str(fmu(tmp_path, ref, 2)), str(fmu(tmp_path, ref, 3))], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0 and proc.stdout.strip().endswith("ok"), proc.stderr[-3000:]


def test_config_build_refuses_bad_toml(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(EXAMPLE_TOML.read_text().replace('[controller]', '[controller]\nn_sets = 0'))
    proc = _build(["--native", "--config", str(bad), "--name", "Bad", "--out",
                   str(tmp_path / "out")])
    assert proc.returncode == 2 and "error" in proc.stderr
    assert not (tmp_path / "out" / "native" / "Bad.fmu").exists()


# ----------------------------------------------------------------------------- binaries

def _unzip(path: Path, dest: Path) -> Path:
    with zipfile.ZipFile(path) as z:
        z.extractall(dest)
    return dest


@pytest.mark.parametrize("version", (2, 3))
@pytest.mark.parametrize("name", NAMES)
def test_binaries_link_and_export(native: Path, tmp_path: Path, name: str, version: int) -> None:
    d = _unzip(fmu(native, name, version), tmp_path)
    linux, win = PLATFORMS[version]
    so = d / "binaries" / linux / f"{name}.so"
    dyn = subprocess.run(["readelf", "-d", str(so)], capture_output=True, text=True,
                         check=True).stdout
    needed = {ln.split("[")[1].rstrip("]") for ln in dyn.splitlines() if "(NEEDED)" in ln}
    assert needed <= {"libc.so.6", "libm.so.6"} and "libc.so.6" in needed, needed
    syms = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True,
                          text=True, check=True).stdout.split("\n")
    exported = {ln.split()[-1] for ln in syms if ln.strip()}
    prefix = f"fmi{version}"
    assert exported and all(s.startswith(prefix) for s in exported), exported
    assert f"{prefix}DoStep" in exported
    dll = d / "binaries" / win / f"{name}.dll"
    pe = subprocess.run(["x86_64-w64-mingw32-objdump", "-p", str(dll)], capture_output=True,
                        text=True, check=True).stdout
    imports = {ln.split(":")[1].strip() for ln in pe.splitlines() if "DLL Name:" in ln}
    assert imports <= {"KERNEL32.dll", "msvcrt.dll"}, imports
    assert f"{prefix}DoStep" in pe
    exports = pe.split("[Ordinal/Name Pointer] Table")[-1]
    assert "model_do_step" not in exports and "fmu_instantiate" not in exports


@pytest.mark.parametrize("version", (2, 3))
@pytest.mark.parametrize("name", ("IT2AFSTC", "TwoLinkArm", "Reference", "Sensor"))
def test_sources_alone_compile_into_a_working_binary(native: Path, tmp_path: Path, name: str,
                                                     version: int) -> None:
    """The unzipped sources/ and fmpy's standard headers, compiled with the source list of the
    model description (FMI 2.0) or buildDescription.xml (FMI 3.0) and nothing else, give a
    binary that behaves as the shipped one (state case: bit-identical replay)."""
    import fmpy

    d = _unzip(fmu(native, name, version), tmp_path / "fmu")
    src = d / "sources"
    if version == 2:
        listed = [f.get("name") for f in _read_md(fmu(native, name, version)).iter("File")]
    else:
        listed = [f.get("name") for f in ET.parse(src / "buildDescription.xml").iter("SourceFile")]
    linux = PLATFORMS[version][0]
    target = d / "binaries" / linux / f"{name}.so"
    target.unlink()
    headers = Path(os.path.dirname(fmpy.__file__)) / "c-code"
    proc = subprocess.run(["gcc", "-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra",
                           "-pedantic", "-I", str(src), "-I", str(headers),
                           *[str(src / f) for f in listed], "-o", str(target), "-lm"],
                          capture_output=True, text=True)
    assert proc.returncode == 0 and not proc.stderr.strip(), proc.stderr
    repacked = tmp_path / f"{name}.fmu"
    with zipfile.ZipFile(repacked, "w") as z:
        for p in sorted(d.rglob("*")):
            if p.is_file():
                z.write(p, p.relative_to(d).as_posix())
    run_case("state,equivalence" if name in PLANTS else "state", repacked)


# ----------------------------------------------------------------------------- behaviour

@pytest.mark.parametrize("version", (2, 3))
@pytest.mark.parametrize("name", PLANTS)
def test_plant_equals_numpy_per_step(native: Path, name: str, version: int) -> None:
    run_case("equivalence", fmu(native, name, version))


_GLUE_CASES = ("bad_vr", "null_pointers", "logging", "fixed_parameter", "state",
               "deserialize_garbage", "reset", "call_order", "instances")


@pytest.mark.parametrize("version", (2, 3))
@pytest.mark.parametrize("name", ("TwoLinkArm", "Reference", "IT2AFSTC", "Sensor"))
def test_glue_behaviour(native: Path, name: str, version: int) -> None:
    """Bad value references, fixed parameters, FMU state, garbage states, reset, call order,
    independent instances (one child process runs the cases in turn)."""
    run_case(",".join(_GLUE_CASES), fmu(native, name, version))


@pytest.mark.parametrize("name", ("FSTC", "FSMC"))
def test_glue_state_other_controllers(native: Path, name: str) -> None:
    run_case("state,deserialize_garbage", fmu(native, name, 2))


@pytest.mark.parametrize("version", (2, 3))
@pytest.mark.parametrize("name", ("TwoLinkArm", "IT2AFSTC", "Sensor"))
def test_nan_input_discards_and_latches(native: Path, name: str, version: int) -> None:
    run_case("nan_input", fmu(native, name, version))


@pytest.mark.parametrize("version", (2, 3))
@pytest.mark.parametrize("name", (*PLANTS, "Sensor"))
def test_bad_parameter_fails_initialization(native: Path, name: str, version: int) -> None:
    run_case("bad_parameter", fmu(native, name, version))


@pytest.mark.parametrize("name", ("TwoLinkArm", "Reference", "IT2AFSTC"))
def test_time_snapping_under_an_accumulated_clock(native: Path, name: str) -> None:
    run_case("time_snapping", fmu(native, name, 2))


def test_time_snapping_fmi3(native: Path) -> None:
    run_case("time_snapping", fmu(native, "Reference", 3))
    run_case("time_variable", fmu(native, "TwoLinkArm", 3))


def test_foreign_state_refused(native: Path) -> None:
    run_case("foreign_state", fmu(native, "TwoLinkArm", 2), fmu(native, "Reference", 2))
    run_case("foreign_state", fmu(native, "IT2AFSTC", 2), fmu(native, "FSTC", 2))
    run_case("foreign_state", fmu(native, "TwoLinkArm", 3), fmu(native, "TwoLinkArm", 2))


def test_serialized_state_layout(native: Path, tmp_path: Path) -> None:
    """The header of a serialized state (magic, version, FMI version, size) as documented in
    fmu_instance.c; a random-bytes blob of the right size is refused (see also the cases)."""
    code = (
        "import sys; sys.path.insert(0, {!r})\n"
        "from _native_glue_cases import Unit\n"
        "u = Unit({!r}); u.init()\n"
        "data = u.serialize(u.get_state())\n"
        "import json; print(json.dumps([data[:8].decode(), int.from_bytes(data[8:12], 'little'),"
        " int.from_bytes(data[12:16], 'little'), int.from_bytes(data[16:24], 'little'),"
        " len(data)]))\n"
    ).format(str(CASES.parent), str(fmu(native, "TwoLinkArm", 3)))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr
    magic, fmt, fmi, size, n = json.loads(proc.stdout.strip().splitlines()[-1])
    assert (magic, fmt, fmi) == ("IT2FMUST", 1, 3) and size == n


def test_random_bytes_never_crash(native: Path) -> None:
    """Deserializing many random blobs of every length near the real one: always fmi2Error."""
    rng = random.Random(11)
    seeds = [rng.randrange(1 << 30) for _ in range(3)]
    code = (
        "import sys, random; sys.path.insert(0, {!r})\n"
        "from _native_glue_cases import Unit, fails\n"
        "u = Unit({!r}); u.init()\n"
        "n = len(u.serialize(u.get_state()))\n"
        "for seed in {!r}:\n"
        "    r = random.Random(seed)\n"
        "    for m in (0, 1, 47, 48, n - 1, n, n + 1):\n"
        "        fails(u.deserialize, bytes(r.getrandbits(8) for _ in range(m)))\n"
        "print('ok')\n"
    ).format(str(CASES.parent), str(fmu(native, "IT2AFSTC", 2)), seeds)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=ROOT, timeout=300)
    assert proc.returncode == 0 and proc.stdout.strip().endswith("ok"), proc.stderr[-3000:]


@pytest.mark.parametrize(("name", "version"),
                         [*((n, 2) for n in NAMES), ("IT2AFSTC", 3)])  # FMI 3.0: its glue
def test_no_global_mutable_state(native: Path, tmp_path: Path, name: str, version: int) -> None:
    """Every shipped C file compiles (without PIC, so const tables land in .rodata) into an
    object with no data, BSS or common symbol: no global mutable state anywhere."""
    import fmpy

    d = _unzip(fmu(native, name, version), tmp_path)
    src = d / "sources"
    headers = Path(os.path.dirname(fmpy.__file__)) / "c-code"
    for c in sorted(src.glob("*.c")):
        obj = tmp_path / f"{c.stem}.o"
        subprocess.run(["gcc", "-std=c99", "-O2", "-fno-pic", "-c", "-I", str(src), "-I",
                        str(headers), str(c), "-o", str(obj)], check=True)
        syms = subprocess.run(["nm", str(obj)], capture_output=True, text=True,
                              check=True).stdout.splitlines()
        writable = [s for s in syms if len(s.split()) == 3 and s.split()[1] in "bBdDgGsScC"]
        assert writable == [], (c.name, writable)


def test_off_grid_steps_are_not_snapped(native: Path) -> None:
    run_case("off_grid", fmu(native, "Reference", 2))


# ----------------------------------------------------------------------------- unit tests

def test_parse_fmi_versions() -> None:
    from fmu_export.native_build import parse_fmi_versions

    assert parse_fmi_versions("2") == (2,)
    assert parse_fmi_versions("3,2") == (2, 3)
    for bad in ("", "1", "2,4", "x", "2;3"):
        with pytest.raises(ValueError, match="--fmi must be 2, 3 or 2,3"):
            parse_fmi_versions(bad)


def _mini():
    """A small declaration: an input, a calculated output, a String and an Integer."""
    from fmu_export.declaration import read_declaration

    return read_declaration({
        "model": "Mini", "description": "d", "experiment": (0.0, 1.0, 0.1),
        "options": {"canGetAndSetFMUstate": True},
        "variables": [
            {"name": "u", "type": "Real", "causality": "input", "start": 0.0},
            {"name": "y", "type": "Real", "causality": "output", "initial": "calculated",
             "unit": "rad", "depends": ["u"], "init_depends": ["mode", "n"]},
            {"name": "mode", "type": "String", "causality": "parameter", "start": "dp5"},
            {"name": "n", "type": "Integer", "causality": "parameter", "start": 3}]})


def test_native_model_description_fmi2() -> None:
    from fmu_export.model_description import LOG_CATEGORIES, render_model_description
    from fmu_export.native_build import native_model_description

    decl = _mini()
    md = ET.fromstring(native_model_description(decl, "{g}", ["a.c", "a.h", "b.c"],
                                                {"kind": "native"}, 2))
    assert md.get("guid") == "{g}" and "native_build" in md.get("generationTool")
    cs = md.find("CoSimulation")
    assert cs.get("canNotUseMemoryManagementFunctions") == "false"
    assert [f.get("name") for f in cs.iter("File")] == ["a.c", "b.c"]
    assert [b.attrib for b in md.iter("Build")] == [{"kind": "native"}]
    py = render_model_description(
        decl.variables, model_name="Mini", guid="{x}", description="d", author="a",
        version="1", license="MIT", generation_tool="t", cosim_options={},
        log_categories=LOG_CATEGORIES, experiment=decl.experiment, build={})
    assert _variables2(md) == _variables2(py)
    assert _structure2(md) == _structure2(py)
    assert [(u.get("index"), u.get("dependencies")) for u in md.iter("Unknown")] == \
        [("2", "1"), ("2", "3 4")]


def test_native_model_description_fmi3() -> None:
    from fmu_export.native_build import native_model_description

    md = ET.fromstring(native_model_description(_mini(), "{g}", [], {"kind": "native"}, 3))
    assert md.get("fmiVersion") == "3.0" and md.get("instantiationToken") == "{g}"
    tags = [(el.tag, el.get("name"), el.get("valueReference")) for el in md.find("ModelVariables")]
    assert tags == [("Float64", "time", "4"), ("Float64", "u", "0"), ("Float64", "y", "1"),
                    ("String", "mode", "2"), ("Int32", "n", "3")]
    mode = md.find("ModelVariables/String")
    assert mode.get("start") is None and mode.find("Start").get("value") == "dp5"
    assert md.find("ModelVariables/Float64[@name='y']").get("start") is None
    assert [(o.get("valueReference"), o.get("dependencies"))
            for o in md.iter("Output")] == [("1", "0")]
    assert [(o.get("valueReference"), o.get("dependencies"))
            for o in md.iter("InitialUnknown")] == [("1", "2 3")]
    assert md.find("Annotations/Annotation").get("type") == "it2afstc-fmu"


def test_native_build_needs_no_pythonfmu_build(tmp_path: Path, monkeypatch) -> None:
    """The native FMU is rendered from the declaration in-process: building one never calls
    pythonfmu's builder (nor a child process that would)."""
    import pythonfmu

    from fmu_export import native_build

    def refuse(*args, **kwargs):
        raise AssertionError("the native build ran a pythonfmu build")

    real_run = native_build.subprocess.run

    def no_python_child(cmd, *args, **kwargs):
        assert cmd[0] != sys.executable, "the native build started a Python child"
        return real_run(cmd, *args, **kwargs)

    monkeypatch.setattr(pythonfmu.FmuBuilder, "build_FMU", refuse)
    monkeypatch.setattr(native_build.subprocess, "run", no_python_child)
    path = native_build.build_native_fmu("Reference", tmp_path, 3)
    assert path == tmp_path / "native-fmi3" / "Reference.fmu" and path.is_file()
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
    assert not any(n.startswith("resources/") for n in names)


def test_unknown_name_refused(tmp_path: Path) -> None:
    from fmu_export.native_build import build_native_all, build_native_fmu

    with pytest.raises(ValueError, match="unknown native FMU 'Nope'"):
        build_native_fmu("Nope", tmp_path)
    with pytest.raises(ValueError, match="must match"):
        build_native_fmu("../evil", tmp_path)
    with pytest.raises(ValueError, match="FMI version"):
        build_native_all(tmp_path, ["Reference"], (4,))
    assert not any(tmp_path.iterdir())


def test_reals_in_messages_read_as_pythons_repr(native: Path, tmp_path: Path) -> None:
    """model_format_real, the one formatter of the native messages, writes every double as
    Python's repr does (the pythonfmu FMUs' messages): positional from 1e-4 to below 1e16,
    exponents of two or more digits outside it, nan and the infinities."""
    from _native_support import compile_format_dump, extract, format_real_mismatches

    exe = compile_format_dump(extract(fmu(native, "Reference", 2), tmp_path), tmp_path)
    wrong = format_real_mismatches([str(exe)], tmp_path)
    assert not wrong, wrong[:10]

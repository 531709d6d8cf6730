"""The native FMUs (``build_fmus.py --native``) under hosts other than this master, each in a
subprocess: fmpy's FMU2Slave and FMU3Slave, libcosimpy from an SSP, a plain C host with no
Python in its environment (FMI 2.0 and 3.0), the win64 binaries under wine64 through a host
cross-compiled with mingw-w64, the FMUs' shipped sources compiled with
``-fsanitize=address,undefined`` against hostile calls, and valgrind on the C host's paper loop.

The C host (``c_host/loop_host.c``) is first checked on an FMU of its own (the compiled
Dahlquist test FMU, Linux and win64) against this master, so its coupling is known right
before it judges the native FMUs.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from _native_support import (
    AARCH64_SYSROOT,
    NATIVE_NAMES,
    ROOT,
    clean_env,
    compile_format_dump,
    compile_host,
    extract,
    fmpy_include,
    format_real_mismatches,
    native_fmus,
    read_csv,
    run_host,
    source_files,
    wine_env,
    write_plan,
)

pytestmark = pytest.mark.fmu
HERE = Path(__file__).resolve().parent
SCENARIOS = HERE / "_native_scenarios.py"
BAD_INPUT_SRC = HERE / "c_host" / "bad_input_host.c"
BAD_INPUT3_SRC = HERE / "c_host" / "bad_input_host3.c"
H = 1e-3
FULL = 20000  # 20 s at 1 ms: the paper run
SHORT = 2000  # 2 s: hosts that are slow (libcosimpy records through Python) or wine
CHECKED = 500  # 0.5 s: the loops under ASan/UBSan or valgrind (tens of times slower)
CYCLES = 3000  # the bad-input and state cycles of the sanitized bad-input host
PAPER = ("IT2AFSTC", "TwoLinkArm", "Reference")


# ------------------------------------------------------------------------------ fixtures

@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("native_hosts")


@pytest.fixture(scope="module")
def native() -> Path:
    """The native FMUs, built once (FMI 2.0 in ``native/``, FMI 3.0 in ``native-fmi3/``)."""
    return native_fmus()


def _paper_ssp(work: Path, fmu_dir: Path, controller: str = "IT2-AFSTC") -> Path:
    from bench.master_cases import paper_ssp

    return paper_ssp(work, controller, fmu_dir)


@pytest.fixture(scope="module")
def ssp2(native, work) -> Path:
    """The paper loop (IT2-AFSTC, arm as printed) as an SSP of the FMI 2.0 native FMUs."""
    return _paper_ssp(work / "ssp2", native / "native")


def fmi3_overrides(native: Path) -> dict[str, Path]:
    return {"Controller": native / "native-fmi3" / "IT2AFSTC.fmu",
            "Arm": native / "native-fmi3" / "TwoLinkArm.fmu",
            "Reference": native / "native-fmi3" / "Reference.fmu"}


def _scenario(*args: str, timeout: float = 300.0) -> None:
    proc = subprocess.run([sys.executable, str(SCENARIOS), *map(str, args)], cwd=str(ROOT),
                          capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0 and "DONE" in proc.stdout, \
        f"scenario {args[0]} failed (rc={proc.returncode}):\n{proc.stdout[-2000:]}\n" \
        f"{proc.stderr[-3000:]}"


def _load(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


@pytest.fixture(scope="module")
def master_full(ssp2, work) -> dict[str, np.ndarray]:
    """This project's master on the native FMUs, 20 s (in a subprocess)."""
    out = work / "master_full.npz"
    _scenario("master", ssp2, FULL, out)
    return _load(out)


@pytest.fixture(scope="module")
def linux_host(work) -> Path:
    return compile_host(work / "host")


def _max_diff(a: dict, b: dict, keys) -> float:
    return max(float(np.max(np.abs(np.asarray(a[k]) - np.asarray(b[k])))) for k in keys)


def _real_keys(d: dict) -> list[str]:
    return [k for k in d if k not in ("time", "wall_s")]


# ------------------------------------------------------------- the C host on its own FMU

def _dahlquist_fmu(dest: Path) -> Path:
    """The compiled Dahlquist test FMU with a linux64 and a win64 binary."""
    src = HERE / "fmus" / "c_dahlquist"
    b = dest / "build"
    (b / "binaries" / "linux64").mkdir(parents=True, exist_ok=True)
    (b / "binaries" / "win64").mkdir(parents=True, exist_ok=True)
    inc = f"-I{fmpy_include()}"
    c = str(src / "cosim_c_dahlquist.c")
    subprocess.run(["gcc", "-shared", "-fPIC", "-O2", inc, c, "-o",
                    str(b / "binaries/linux64/cosim_c_dahlquist.so")], check=True,
                   capture_output=True, timeout=120)
    mingw = shutil.which("x86_64-w64-mingw32-gcc")
    if mingw:
        subprocess.run([mingw, "-shared", "-O2", inc, c, "-o",
                        str(b / "binaries/win64/cosim_c_dahlquist.dll")], check=True,
                       capture_output=True, timeout=120)
    fmu = dest / "Dahlquist.fmu"
    with zipfile.ZipFile(fmu, "w") as zf:
        zf.write(src / "modelDescription.xml", "modelDescription.xml")
        for f in (b / "binaries").rglob("*.*"):
            zf.write(f, str(f.relative_to(b)))
    return fmu


@pytest.fixture(scope="module")
def dahlquist_ssp(work) -> Path:
    """Two Dahlquist FMUs in a chain (A.x -> B.u), both parametrised."""
    from cosim.engine.ssp import Connection, System, write_ssp

    fmu = _dahlquist_fmu(work / "dahlquist")
    system = System(name="chain", components={"A": fmu, "B": fmu},
                    connections=[Connection("A", "x", "B", "u")],
                    parameters={"A.k": 2.0, "A.x0": 1.5, "B.k": 0.5, "B.x0": -1.0},
                    start_time=0.0, stop_time=1.0)
    return write_ssp(work / "dahlquist" / "chain.ssp", system)


def test_c_host_equals_master_on_a_compiled_test_fmu(linux_host, dahlquist_ssp, work):
    d = work / "dq_linux"
    d.mkdir()
    plan = d / "plan.txt"
    keys = write_plan(plan, dahlquist_ssp, steps=1000, csv=d / "out.csv")
    r = run_host([linux_host], plan, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.steps == 1000
    out = d / "m.npz"
    _scenario("master", dahlquist_ssp, 1000, out)
    m = _load(out)
    c = read_csv(d / "out.csv")
    assert sorted(keys) == ["A.x", "B.x"]
    for k in ["time", *keys]:
        np.testing.assert_array_equal(c[k], m[k], err_msg=k)
    assert abs(m["B.x"][-1]) > 1e-3  # the connection mattered (B is driven by A)


def test_c_host_rejects_bad_plans(linux_host, tmp_path):
    cases = {
        "no unit": "fmi 2\nstep 0.001\nsteps 10\n",
        "bad fmi": "fmi 4\n",
        "bad step": "step -1\n",
        "unknown": "frobnicate 1\n",
        "bad unit index": "fmi 2\nstep 0.001\nsteps 1\nunit A g - /nonexistent.so\nset 3 R 0 1\n",
    }
    for what, text in cases.items():
        p = tmp_path / "plan.txt"
        p.write_text(text)
        r = run_host([linux_host], p, timeout=30)
        assert r.returncode == 1, what
        assert "plan" in r.stderr, (what, r.stderr)
    p.write_text("fmi 2\nstep 0.001\nsteps 1\nunit A g - /nonexistent/lib.so\n")
    r = run_host([linux_host], p, timeout=30)
    assert r.returncode == 1 and "cannot load /nonexistent/lib.so" in r.stderr, r.stderr


# ------------------------------------------------------------------------- wine (win64)

def _wine_binary() -> str | None:
    for cand in (shutil.which("wine64"), "/usr/lib/wine/wine64", shutil.which("wine")):
        if cand and os.path.exists(cand):
            return cand
    return None


@pytest.fixture(scope="module")
def wine(work):
    """(wine binary, environment, win64 host) after a first start in a prefix of our own;
    fails (not skips) with the reason when wine cannot run win64 programs here."""
    exe = _wine_binary()
    if exe is None:
        pytest.fail("wine64 is not installed (Debian package wine64, installed by .ci/run): "
                    "the win64 binaries cannot be exercised on this machine")
    try:
        host = compile_host(work / "host_win64", target="win64")
    except RuntimeError as e:
        pytest.fail(f"cannot cross-compile the win64 host: {e}")
    prefix = work / "wineprefix"
    env = wine_env(prefix)
    try:
        # first start: wine creates the prefix (slow); the host without a plan prints usage
        proc = subprocess.run([exe, str(host)], env=env, capture_output=True, text=True,
                              timeout=300)
    except subprocess.TimeoutExpired:
        pytest.fail(f"wine ({exe}) did not start a win64 console program within 300 s "
                    f"(prefix {prefix})")
    if "usage:" not in proc.stderr:
        pytest.fail(f"wine ({exe}) cannot run a win64 console program here: rc="
                    f"{proc.returncode}, stderr: {proc.stderr[-1500:]}")
    yield exe, env, host
    server = shutil.which("wineserver") or "/usr/lib/wine/wineserver64"
    if os.path.exists(server):  # stop this prefix's wineserver (only ours)
        subprocess.run([server, "-k"], env=env, capture_output=True, timeout=60)


def test_win64_sensor_noise_is_numpys_but_for_rare_tail_ulps(wine, work):
    """The Sensor's noise compiled for win64 (mingw-w64) and run under wine: numpy's normals
    bit for bit except tail samples (|x| > r, about 1 in 4000), whose log1p is the platform's:
    measured 4 of 4,000,000 differing, each by one unit in the last place (the stream stays
    aligned: the next samples equal numpy's)."""
    from fmu_plant.ziggurat import ZIGGURAT_R

    exe, env, _ = wine
    src = ROOT / "fmu_plant" / "c"
    dump = work / "sensor_noise_dump.exe"
    subprocess.run(["x86_64-w64-mingw32-gcc", "-std=c99", "-O2", "-ffp-contract=off", "-Wall",
                    "-Wextra", "-pedantic", "-Werror", f"-I{src}",
                    str(HERE / "c_host" / "sensor_noise_dump.c"), str(src / "sensor_noise.c"),
                    str(src / "sensor_ziggurat.c"), "-o", str(dump)], check=True,
                   capture_output=True, text=True, timeout=120)
    n, out = 4_000_000, work / "noise_win64.bin"
    proc = subprocess.run([exe, str(dump), "3", "1", str(n), str(out)], env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    got = np.fromfile(out, dtype=np.float64)
    want = np.random.Generator(np.random.PCG64(np.random.SeedSequence([3, 1]))) \
        .standard_normal(n)
    assert len(got) == n
    differ = np.nonzero(got.view(np.uint64) != want.view(np.uint64))[0]
    assert len(differ) <= 40, len(differ)  # 1e-5; measured 4
    assert np.all(np.abs(want[differ]) > float(ZIGGURAT_R)), want[differ]  # tail samples
    assert np.all(np.abs(got[differ].view(np.int64) - want[differ].view(np.int64)) == 1)


def test_win64_messages_read_as_pythons_repr(wine, native, work):
    """The native messages' formatter compiled for win64 (msvcrt's printf, whose exponents
    have three digits) writes every double as Python's repr does, as on Linux."""
    exe, env, _ = wine
    d = work / "format_win64"
    d.mkdir()
    dump = compile_format_dump(extract(native / "native" / "Reference.fmu", d), d, "win64")
    wrong = format_real_mismatches([exe, str(dump)], d, env=env)
    assert not wrong, wrong[:10]


def test_win64_host_equals_linux_host_on_the_test_fmu(wine, linux_host, dahlquist_ssp, work):
    exe, env, host = wine
    d = work / "dq_win"
    d.mkdir()
    plan_w, plan_l = d / "plan_win.txt", d / "plan_linux.txt"
    write_plan(plan_w, dahlquist_ssp, platform="win64", steps=1000, csv=d / "win.csv")
    write_plan(plan_l, dahlquist_ssp, steps=1000, csv=d / "linux.csv")
    rw = run_host([exe, host], plan_w, env=env, timeout=120)
    rl = run_host([linux_host], plan_l, timeout=60)
    assert rw.returncode == 0, rw.stderr
    assert rl.returncode == 0, rl.stderr
    assert rw.checksum == rl.checksum  # forward Euler: IEEE arithmetic only, bit-identical
    w, lx = read_csv(d / "win.csv"), read_csv(d / "linux.csv")
    np.testing.assert_array_equal(w["B.x"], lx["B.x"])


# ------------------------------------------------------------------ the native FMUs

def test_native_fmus_carry_linux64_and_win64(native):
    for sub, plats in (("native", ("linux64", "win64")),
                       ("native-fmi3", ("x86_64-linux", "x86_64-windows", "aarch64-linux"))):
        for name in ("IT2AFSTC", "FSTC", "FSMC", "TwoLinkArm", "Reference"):
            with zipfile.ZipFile(native / sub / f"{name}.fmu") as zf:
                names = set(zf.namelist())
            suffix = {"linux64": ".so", "x86_64-linux": ".so", "aarch64-linux": ".so"}
            for p in plats:
                lib = f"binaries/{p}/{name}{suffix.get(p, '.dll')}"
                assert lib in names, (sub, name, lib)


def test_c_host_runs_the_paper_loop_without_python(linux_host, ssp2, master_full, work):
    d = work / "c2"
    d.mkdir()
    plan = d / "plan.txt"
    keys = write_plan(plan, ssp2, steps=FULL, csv=d / "out.csv")
    env = clean_env()
    for var in ("PYTHONHOME", "PYTHONPATH", "LD_PRELOAD"):
        assert var not in env
    assert not any(k.startswith("PYTHON") for k in env)
    r = run_host([linux_host], plan, env=env, timeout=120)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.steps == FULL
    c = read_csv(d / "out.csv")
    assert len(c["time"]) == FULL + 1
    assert set(keys) == set(_real_keys(master_full))
    np.testing.assert_array_equal(c["time"], master_full["time"])
    diff = _max_diff(c, master_full, keys)
    assert diff == 0.0, f"C host vs master: max |diff| = {diff}"
    assert np.all(np.isfinite(c["Arm.q[1]"]))


def test_c_host_fmi3_runs_the_paper_loop(linux_host, ssp2, native, master_full, work):
    d = work / "c3"
    d.mkdir()
    plan = d / "plan.txt"
    keys = write_plan(plan, ssp2, fmi=3, steps=FULL, csv=d / "out.csv",
                      fmus=fmi3_overrides(native))
    r = run_host([linux_host], plan, timeout=120)
    assert r.returncode == 0, r.stderr[-3000:]
    c = read_csv(d / "out.csv")
    diff = _max_diff(c, master_full, keys)
    assert diff == 0.0, f"C host FMI 3.0 vs master FMI 2.0: max |diff| = {diff}"


@pytest.mark.parametrize("fmi", [2, 3])
def test_fmpy_slaves_run_the_paper_loop(fmi, ssp2, native, master_full, work):
    out = work / f"fmpy{fmi}.npz"
    over = [] if fmi == 2 else [f"{k}={v}" for k, v in fmi3_overrides(native).items()]
    _scenario("fmpy", fmi, ssp2, FULL, out, *over)
    f = _load(out)
    keys = _real_keys(master_full)
    assert set(keys) <= set(f)
    diff = _max_diff(f, master_full, keys)
    assert diff == 0.0, f"fmpy FMU{fmi}Slave loop vs master: max |diff| = {diff}"


def test_libcosim_runs_the_native_ssp_like_master_jacobi(ssp2, work):
    from bench.master_cases import run_libcosim

    names = ["Arm.q[1]", "Arm.q[2]", "Arm.dq[1]", "Controller.u[1]", "Controller.u[2]",
             "Controller.s[1]", "Reference.q_ref[1]"]
    lc = run_libcosim(ssp2, H, SHORT * H, names)
    out = work / "master_jacobi.npz"
    _scenario("master", ssp2, SHORT, out, "jacobi")
    m = _load(out)
    for k in names:
        assert np.all(np.isfinite(lc[k])), k
    diff = max(float(np.max(np.abs(lc[k] - m[k][1:]))) for k in names)
    print(f"libcosim vs master (Jacobi), {SHORT} steps: max |diff| {diff:.3g}")
    assert diff <= 1e-12, f"libcosim vs master (Jacobi): max |diff| = {diff}"


def test_win64_binaries_under_wine_equal_linux64(wine, linux_host, ssp2, native, work):
    exe, env, host = wine
    for fmi in (2, 3):
        d = work / f"wine{fmi}"
        d.mkdir()
        over = fmi3_overrides(native) if fmi == 3 else None
        write_plan(d / "w.txt", ssp2, fmi=fmi, platform="win64", steps=SHORT,
                   csv=d / "w.csv", fmus=over)
        write_plan(d / "l.txt", ssp2, fmi=fmi, steps=SHORT, csv=d / "l.csv", fmus=over)
        rw = run_host([exe, host], d / "w.txt", env=env, timeout=180)
        rl = run_host([linux_host], d / "l.txt", timeout=60)
        assert rw.returncode == 0, rw.stderr[-3000:]
        assert rl.returncode == 0, rl.stderr[-3000:]
        assert rw.steps == SHORT
        w, lx = read_csv(d / "w.csv"), read_csv(d / "l.csv")
        keys = _real_keys(lx)
        diff = max(float(np.max(np.abs(w[k] - lx[k]) / np.maximum(1.0, np.abs(lx[k]))))
                   for k in keys)
        print(f"FMI {fmi}: win64 under wine vs linux64, {SHORT} steps: max rel diff {diff:.3g}"
              f", checksums {'equal' if rw.checksum == rl.checksum else 'differ'}")
        assert diff <= 1e-12, f"FMI {fmi}: win64 vs linux64 max |diff| = {diff}"


# ------------------------------------------------------------ aarch64-linux (qemu-user)

@pytest.fixture(scope="module")
def aarch64(work) -> list[str]:
    """``qemu-aarch64 -L <sysroot> loop_host_aarch64``: the C host cross-compiled for
    aarch64-linux; fails (not skips) with the reason when it cannot run here."""
    qemu = shutil.which("qemu-aarch64")
    if qemu is None:
        pytest.fail("qemu-aarch64 is not installed (Debian package qemu-user, installed by "
                    ".ci/run): the aarch64-linux binaries cannot be exercised on this machine")
    if not (AARCH64_SYSROOT / "lib").is_dir():
        pytest.fail(f"no aarch64 C runtime in {AARCH64_SYSROOT} (Debian libc6-dev-arm64-cross)")
    try:
        host = compile_host(work / "host_aarch64", target="aarch64-linux")
    except RuntimeError as e:
        pytest.fail(f"cannot cross-compile the aarch64 host: {e}")
    cmd = [qemu, "-L", str(AARCH64_SYSROOT), str(host)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    if "usage:" not in proc.stderr:
        pytest.fail(f"qemu-aarch64 cannot run the aarch64 host: rc={proc.returncode}, "
                    f"stderr: {proc.stderr[-1500:]}")
    return cmd


def _elf_machine(data: bytes) -> int:
    assert data[:4] == b"\x7fELF" and data[4] == 2 and data[5] == 1  # ELF64, little-endian
    return int.from_bytes(data[18:20], "little")


def test_fmi3_aarch64_binaries_are_aarch64_elf(native):
    for name in NATIVE_NAMES:
        with zipfile.ZipFile(native / "native-fmi3" / f"{name}.fmu") as zf:
            arm = zf.read(f"binaries/aarch64-linux/{name}.so")
            x86 = zf.read(f"binaries/x86_64-linux/{name}.so")
        assert _elf_machine(arm) == 183, name  # EM_AARCH64
        assert _elf_machine(x86) == 62, name  # EM_X86_64


def test_aarch64_binaries_under_qemu_equal_x86_64(aarch64, linux_host, ssp2, native, work):
    d = work / "aarch64"
    d.mkdir()
    over = fmi3_overrides(native)
    write_plan(d / "a.txt", ssp2, fmi=3, platform="aarch64-linux", steps=SHORT,
               csv=d / "a.csv", fmus=over)
    write_plan(d / "l.txt", ssp2, fmi=3, steps=SHORT, csv=d / "l.csv", fmus=over)
    ra = run_host([*aarch64], d / "a.txt", timeout=300)
    rl = run_host([linux_host], d / "l.txt", timeout=60)
    assert ra.returncode == 0, ra.stderr[-3000:]
    assert rl.returncode == 0, rl.stderr[-3000:]
    assert ra.steps == SHORT
    a, lx = read_csv(d / "a.csv"), read_csv(d / "l.csv")
    keys = _real_keys(lx)
    assert set(keys) == set(_real_keys(a)) and len(keys) > 10
    np.testing.assert_array_equal(a["time"], lx["time"])
    diff = max(float(np.max(np.abs(a[k] - lx[k]) / np.maximum(1.0, np.abs(lx[k]))))
               for k in keys)
    absdiff = _max_diff(a, lx, keys)
    print(f"FMI 3: aarch64-linux under qemu vs x86_64-linux, {SHORT} steps: max rel diff "
          f"{diff:.3g}, max abs diff {absdiff:.3g}, checksums "
          f"{'equal' if ra.checksum == rl.checksum else 'differ'}")
    assert np.all(np.isfinite(a["Arm.q[1]"]))
    assert diff <= 1e-12, f"aarch64 vs x86_64 max relative diff = {diff}"


# ---------------------------------------------------------------- sanitizers and valgrind

_BAD = {  # per FMU: a Real input, a Real output, a bad parameter, an Integer/Boolean variable
    # (FSTC's sources are IT2AFSTC's and FSMC's: its type-1 bank is FSMC's, its reaching law
    # IT2AFSTC's; test_native_health runs its hostile cases)
    "IT2AFSTC": ("q[1]", "u[1]", ("lambda[1]", "-1"), "clipped_count"),
    "FSMC": ("q[1]", "u[1]", ("lambda[1]", "-1"), "clipped_count"),
    "TwoLinkArm": ("u[1]", "q[1]", ("m1", "-1"), "mass_variation"),
    "Reference": (None, "q_ref[1]", ("amplitude[1]", "inf"), None),
}


def _compile_sanitized(fmu: Path, dest: Path) -> tuple[Path, object]:
    """The bad-input host of the FMU's FMI version linked statically with the FMU's shipped
    sources, under ASan + UBSan."""
    from fmpy import read_model_description

    d = extract(fmu, dest)
    md = read_model_description(str(d))
    harness = BAD_INPUT_SRC if md.fmiVersion.startswith("2") else BAD_INPUT3_SRC
    exe = dest / f"{fmu.stem}_asan"
    cmd = ["gcc", "-std=c99", "-O1", "-g", "-fno-omit-frame-pointer", "-ffp-contract=off",
           "-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-Wall", "-Wextra",
           f"-I{d / 'sources'}", f"-I{fmpy_include()}", str(harness),
           *map(str, source_files(d)), "-lm", "-o", str(exe)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"{fmu.name}: {' '.join(cmd)}\n{proc.stderr[-3000:]}"
    return exe, md


def _bad_args(md, name: str, cycles: int) -> list[str]:
    vr = {v.name: v.valueReference for v in md.modelVariables}
    inp, outp, (bad, bad_val), integer = _BAD[name]
    args = [md.guid, f"output={vr[outp]}", f"badparam={vr[bad]}:{bad_val}", f"cycles={cycles}"]
    if inp:
        args.append(f"input={vr[inp]}")
    if integer:
        args.append(f"integer={vr[integer]}")
    return args


#: The FMI versions of the sanitized hosts: FMI 2.0 (the host counts the blocks it lent); the FMI
#: 3.0 glue runs under ASan and UBSan in the fuzz harness (test_native_fuzz, every FMU and both
#: versions), which compiles the same model sources.
SANITIZED_FMI = [2]


@pytest.mark.parametrize("fmi", SANITIZED_FMI)
@pytest.mark.parametrize("name", list(_BAD))
def test_sanitized_sources_survive_bad_input_and_cycles(name, fmi, native, work):
    sub = "native" if fmi == 2 else "native-fmi3"
    exe, md = _compile_sanitized(native / sub / f"{name}.fmu", work / f"asan{fmi}" / name)
    env = clean_env({"ASAN_OPTIONS": "detect_leaks=1:halt_on_error=1:abort_on_error=0",
                     "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1"})
    proc = subprocess.run([str(exe), *_bad_args(md, name, CYCLES)], capture_output=True,
                          text=True, env=env, timeout=300)
    report = proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "AddressSanitizer" not in proc.stderr, report
    assert "LeakSanitizer" not in proc.stderr, report
    assert "runtime error" not in proc.stderr, report
    assert proc.returncode == 0, report
    assert f"CYCLES {CYCLES}" in proc.stdout and "FAILURES 0" in proc.stdout, report
    if fmi == 2:  # FMI 2.0: every block went through the host's allocateMemory/freeMemory
        assert "LIVE_BLOCKS 0" in proc.stdout


def test_valgrind_on_the_c_host_paper_loop(ssp2, work):
    vg = shutil.which("valgrind")
    assert vg, "valgrind is not installed (Debian package valgrind)"
    host = compile_host(work / "host_debug", debug=True)
    d = work / "vg"
    d.mkdir()
    write_plan(d / "plan.txt", ssp2, steps=CHECKED, csv=d / "out.csv")
    proc = subprocess.run([vg, "--error-exitcode=1", "--leak-check=full",
                           "--show-leak-kinds=all", "--errors-for-leak-kinds=all",
                           str(host), str(d / "plan.txt")], capture_output=True, text=True,
                          env=clean_env(), timeout=300)
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert "ERROR SUMMARY: 0 errors" in proc.stderr, proc.stderr[-4000:]
    assert ("All heap blocks were freed" in proc.stderr
            or "definitely lost: 0 bytes" in proc.stderr), proc.stderr[-4000:]
    assert f"STEPS {CHECKED}" in proc.stdout


def _sanitized_fmu(fmu: Path, dest: Path) -> Path:
    """A copy of ``fmu`` whose linux binary is rebuilt from its shipped sources with
    ASan + UBSan (FMI 2.0: the ``SourceFiles`` list; FMI 3.0: ``buildDescription.xml``)."""
    from xml.etree import ElementTree as ET

    d = extract(fmu, dest / "src")
    root = ET.parse(d / "modelDescription.xml").getroot()
    plat = "linux64" if root.get("fmiVersion", "").startswith("2") else "x86_64-linux"
    ident = root.find("CoSimulation").get("modelIdentifier")
    files = source_files(d)
    lib = dest / f"{ident}.so"
    cmd = ["gcc", "-std=c99", "-O1", "-g", "-fPIC", "-shared", "-fno-omit-frame-pointer",
           "-ffp-contract=off", "-fsanitize=address,undefined", "-fno-sanitize-recover=all",
           f"-I{d / 'sources'}", f"-I{fmpy_include()}",
           *map(str, files), "-lm", "-o", str(lib)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"{fmu.name}: {proc.stderr[-3000:]}"
    out = dest / fmu.name
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(out, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == f"binaries/{plat}/{ident}.so":
                data = lib.read_bytes()
            zout.writestr(item, data)
    return out


@pytest.mark.parametrize("fmi", SANITIZED_FMI)
def test_sanitized_libraries_run_the_paper_loop(fmi, ssp2, native, work):
    """The shipped sources as ASan/UBSan shared libraries, dlopen-ed by an ASan host (no
    LD_PRELOAD): the paper loop for 0.5 s, clean, and equal to the optimised build's run."""
    d = work / f"asan_loop{fmi}"
    host = compile_host(d / "host", sanitize=True)
    sub = "native" if fmi == 2 else "native-fmi3"
    fmus = {comp: _sanitized_fmu(native / sub / f"{n}.fmu", d / n)
            for comp, n in (("Controller", "IT2AFSTC"), ("Arm", "TwoLinkArm"),
                            ("Reference", "Reference"))}
    write_plan(d / "plan.txt", ssp2, fmi=fmi, steps=CHECKED, fmus=fmus, csv=d / "asan.csv")
    env = clean_env({"ASAN_OPTIONS": "detect_leaks=1:halt_on_error=1",
                     "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1"})
    assert "LD_PRELOAD" not in env
    r = run_host([host], d / "plan.txt", env=env, timeout=300)
    assert "Sanitizer" not in r.stderr and "runtime error" not in r.stderr, r.stderr[-4000:]
    assert r.returncode == 0 and r.steps == CHECKED, r.stderr[-4000:]
    over = fmi3_overrides(native) if fmi == 3 else None
    write_plan(d / "plain.txt", ssp2, fmi=fmi, steps=CHECKED, fmus=over, csv=d / "plain.csv",
               unzip_root=d / "plain")
    rp = run_host([compile_host(d / "plain_host")], d / "plain.txt", timeout=60)
    assert rp.returncode == 0, rp.stderr[-3000:]
    a, b = read_csv(d / "asan.csv"), read_csv(d / "plain.csv")
    diff = _max_diff(a, b, _real_keys(b))
    print(f"FMI {fmi}: ASan/UBSan -O1 libraries vs shipped -O2 binaries: max |diff| {diff:.3g}")
    assert diff <= 1e-9, f"ASan build (-O1) vs the shipped binary (-O2): max |diff| = {diff}"


@pytest.mark.parametrize("controller", ["FSTC", "FSMC"])
def test_c_host_runs_the_baseline_loops(controller, linux_host, native, work):
    d = work / f"c_{controller}"
    ssp = _paper_ssp(d, native / "native", controller)
    write_plan(d / "plan.txt", ssp, steps=SHORT, csv=d / "out.csv")
    r = run_host([linux_host], d / "plan.txt", timeout=60)
    assert r.returncode == 0 and r.steps == SHORT, r.stderr[-3000:]
    out = d / "master.npz"
    _scenario("master", ssp, SHORT, out)
    m, c = _load(out), read_csv(d / "out.csv")
    diff = _max_diff(c, m, _real_keys(m))
    assert diff == 0.0, f"{controller}: C host vs master: max |diff| = {diff}"

"""The native Sensor noise (``fmu_plant/c/sensor_noise.c``) against numpy, bit for bit.

The C generator is compiled as the native FMU build compiles it and called through ctypes. Its
seeded PCG64 states, its first 200 000 normals of several (seed, channel) pairs and the draws
each normal took equal numpy's; the ziggurat tables that ``fmu_plant.ziggurat`` computes take
numpy's decision at every ``ki`` and ``fi`` boundary (crafted generator states); the committed
``sensor_ziggurat.c`` is the module's current rendering.
"""

from __future__ import annotations

import ctypes
import math
import subprocess

import numpy as np
import pytest

from fmu_plant import ziggurat

C_DIR = ziggurat.C_PATH.parent
CFLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-Werror", "-ffp-contract=off"]
MULT = (2549297995355413924 << 64) | 4865540595714422341  # PCG64's multiplier
M64, M128 = 2**64 - 1, 2**128 - 1
N = 200_000


class SensorNoise(ctypes.Structure):
    _fields_ = [(name, ctypes.c_uint64) for name in ("state_hi", "state_lo", "inc_hi", "inc_lo")]

    def as_numpy(self) -> dict:
        return {"state": (self.state_hi << 64) | self.state_lo,
                "inc": (self.inc_hi << 64) | self.inc_lo}


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    out = tmp_path_factory.mktemp("sensor_noise") / "libsensor_noise.so"
    subprocess.run(["gcc", *CFLAGS, "-fPIC", "-shared", "-o", str(out),
                    str(C_DIR / "sensor_noise.c"), str(C_DIR / "sensor_ziggurat.c"), "-lm"],
                   check=True, capture_output=True, text=True)
    dll = ctypes.CDLL(str(out))
    dll.sensor_noise_seed.argtypes = [ctypes.POINTER(SensorNoise), ctypes.c_uint64,
                                      ctypes.c_uint32]
    dll.sensor_noise_seed.restype = None
    dll.sensor_noise_normal.argtypes = [ctypes.POINTER(SensorNoise)]
    dll.sensor_noise_normal.restype = ctypes.c_double
    return dll


def seeded(lib, seed: int, channel: int) -> SensorNoise:
    g = SensorNoise()
    lib.sensor_noise_seed(ctypes.byref(g), seed, channel)
    return g


def numpy_pcg(seed: int, channel: int) -> np.random.PCG64:
    return np.random.PCG64(np.random.SeedSequence([seed, channel]))


@pytest.mark.parametrize("seed", [0, 1, 7, 2**32 + 5, 2**63 - 1])
def test_seeded_state_is_numpys(lib, seed):
    for channel in range(4):
        assert seeded(lib, seed, channel).as_numpy() == numpy_pcg(seed, channel).state["state"]


def draws_per_sample(start: dict, lows: list[int]) -> np.ndarray:
    """How many PCG64 draws each sample took, from the low state word after each sample (the
    low 64 bits of the LCG are an LCG of their own)."""
    lo, inc_lo, step = start["state"] & M64, start["inc"] & M64, 0
    draws, last = [], 0
    for target in lows:
        while lo != target:
            lo, step = (lo * (MULT & M64) + inc_lo) & M64, step + 1
        draws.append(step - last)
        last = step
    return np.array(draws)


@pytest.mark.parametrize("seed,channel", [(0, 0), (1, 2), (2**32 + 5, 3), (2**63 - 1, 1)])
def test_first_normals_are_numpys_bit_for_bit(lib, seed, channel):
    g = seeded(lib, seed, channel)
    start = g.as_numpy()
    gp, normal = ctypes.byref(g), lib.sensor_noise_normal
    out, lows = np.empty(N), []
    for k in range(N):
        out[k] = normal(gp)
        lows.append(g.state_lo)
    bits = numpy_pcg(seed, channel)
    want = np.random.Generator(bits).standard_normal(N)
    assert np.array_equal(out.view(np.uint64), want.view(np.uint64))
    assert g.as_numpy() == bits.state["state"]  # the same draws in all
    # the paths taken: a sample's first draw picks its strip; one draw is the fast path
    draws = draws_per_sample(start, lows)
    raw = numpy_pcg(seed, channel).random_raw(int(draws.sum()))
    first = raw[np.concatenate([[0], np.cumsum(draws)[:-1]])]
    slow = draws > 1
    strip0 = (first & np.uint64(0xFF)) == 0
    tail, wedge = slow & strip0, slow & ~strip0
    assert np.all(np.abs(want[tail]) >= float(ziggurat.ZIGGURAT_R))
    assert tail.sum() >= 20, tail.sum()  # the tail: about 50 in 200 000
    assert (wedge & (draws == 2)).sum() >= 1000  # wedge accepted at once: about 1 600
    assert (wedge & (draws > 2)).sum() >= 1000  # wedge rejected, drawn again: about 1 300


# --- the tables at numpy's decision boundaries, through crafted PCG64 states ---------------

def crafted(raw0: int, raw1: int, rng: np.random.Generator) -> dict:
    """A PCG64 state whose next two outputs are raw0, raw1 (XSL-RR inverted for a random high
    word, the increment solved for)."""
    def state_with_output(out: int, hi: int) -> int:
        rot = hi >> 58
        return (hi << 64) | ((((out << rot) | (out >> (64 - rot))) & M64) ^ hi)

    s1 = state_with_output(raw0, int(rng.integers(0, 2**63)) << 1)
    s2 = state_with_output(raw1, int(rng.integers(0, 2**63)) << 1)
    if (s2 - s1 * MULT) % 2 == 0:
        s2 = state_with_output(raw1, (s2 >> 64) | 1)
    inc = (s2 - s1 * MULT) & M128
    return {"state": ((s1 - inc) * pow(MULT, -1, 2**128)) & M128, "inc": inc}


def normal_from(lib, state: dict) -> tuple[float, int, float]:
    """numpy's next normal from ``state``, the draws it took, and the C generator's."""
    bits = np.random.PCG64()
    bits.state = {"bit_generator": "PCG64", "state": state, "has_uint32": 0, "uinteger": 0}
    x = float(np.random.Generator(bits).standard_normal())
    end, s, draws = bits.state["state"]["state"], state["state"], 0
    while s != end:
        s, draws = (s * MULT + state["inc"]) & M128, draws + 1
    g = SensorNoise(state["state"] >> 64, state["state"] & M64, state["inc"] >> 64,
                    state["inc"] & M64)
    return x, draws, lib.sensor_noise_normal(ctypes.byref(g))


def wedge_flip(fi: list[float], idx: int, density: float) -> int | None:
    """The smallest k at which numpy's wedge test of strip idx, with U = k / 2**53, rejects a
    point of density ``density`` (None if it accepts or rejects all U)."""
    def accepts(k: int) -> bool:
        return (fi[idx - 1] - fi[idx]) * (k / 2**53) + fi[idx] < density

    lo, hi = 0, 2**53 - 1
    if not accepts(lo) or accepts(hi):
        return None
    while hi - lo > 1:  # accepts(lo), not accepts(hi)
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if accepts(mid) else (lo, mid)
    return hi


def test_tables_take_numpys_decisions_at_every_boundary(lib):
    ki, wi, fi = ziggurat.ziggurat_tables()
    rng = np.random.default_rng(2024)
    wedge_probes = 0
    for idx in range(256):
        # ki: rabs = ki - 1 is the fast path (one draw), rabs = ki is not
        for rabs in (ki[idx] - 1, ki[idx]):
            if rabs < 0:
                continue
            x, draws, c = normal_from(lib, crafted(idx | (rabs << 9), 0, rng))
            assert (draws == 1) == (rabs < ki[idx]), (idx, rabs, draws)
            assert c == x and (draws > 1 or x == rabs * wi[idx])
        if idx == 0:
            continue
        # fi: for a few x in the wedge, the uniform at which the wedge test flips
        for _ in range(6):
            rabs = int(rng.integers(ki[idx], 2**52))
            x = rabs * wi[idx]
            flip = wedge_flip(fi, idx, math.exp(-0.5 * x * x))
            if flip is None:
                continue
            for k, accept in ((flip - 1, True), (flip, False)):
                got, draws, c = normal_from(lib, crafted(idx | (rabs << 9), k << 11, rng))
                assert ((draws == 2) and got == x) == accept, (idx, rabs, k, draws)
                assert c == got
                wedge_probes += 1
    assert wedge_probes > 2500


def test_committed_tables_are_the_modules():
    assert ziggurat.C_PATH.read_text(encoding="utf-8") == ziggurat.render_c()

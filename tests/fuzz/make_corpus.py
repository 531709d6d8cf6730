"""Write the seed corpora of the libFuzzer harnesses: ``fuzz_fmi.c`` (native FMUs,
``tests/fuzz/corpus/seeds``) and ``fuzz_xlib.c`` (the export library of the pythonfmu FMUs,
``tests/fuzz/corpus/xlib``): byte programs in each harness's encoding that initialise the FMU,
step it on the grid, set huge inputs, jump in time, take/restore/serialize/forge states and
reset (``fuzz_xlib.c``: also instantiate with bad GUIDs and resource locations). Run once; the
files are in the repo.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["SEEDS", "XLIB_SEEDS", "write"]

END_PARAMS = b"\xff"
STEP = b"\x02"
STEP_H = b"\x12"  # op 2 with the 0x10 flag: a drawn h follows (one byte: a special value)
STEP_T = b"\x22"  # op 2 with the 0x20 flag: a drawn t follows
GET, SET, FORGE, RESET, TERM = b"\x04", b"\x05", b"\x06", b"\x07", b"\x47"


def _input(var: int, special: int) -> bytes:
    return b"\x00" + bytes([var, special])


SEEDS: dict[str, bytes] = {
    "steps": END_PARAMS + STEP * 40,
    "huge_input": END_PARAMS + STEP * 5 + b"".join(_input(v, 7) for v in range(8)) + STEP * 5,
    "big_input": END_PARAMS + STEP * 3 + b"".join(_input(v, 5) for v in range(8)) + STEP * 5,
    "h_1e300": END_PARAMS + STEP * 3 + STEP_H + b"\x07" + STEP * 3,
    "t_minus": END_PARAMS + STEP_T + b"\x08" + STEP * 4,
    "dbl_max": END_PARAMS + b"\x32\x09\x09" + STEP * 2,
    "states": END_PARAMS + STEP * 5 + GET + STEP * 5 + SET + STEP * 3 + GET + SET,
    "forge": END_PARAMS + STEP * 5 + GET + FORGE + b"\x00\x10\x00" + FORGE + b"\x01\x00\x07"
             + FORGE + b"\x00\x40\x0c",
    "reset": END_PARAMS + STEP * 5 + RESET + STEP * 5 + TERM,
    "params": b"\x01\x20\x0e\x01\x21\x0c\x01\x05\x02\x01\x06\x03" + END_PARAMS + STEP * 10
              + STEP_H + b"\x0d",
}


# fuzz_xlib.c: byte 0 the instantiation (0: good), then op & 15 the operation
X_INIT, X_STEP, X_STEPS16, X_RESET, X_TERM = b"\x00", b"\x02", b"\xfd", b"\x0a", b"\x0b"
X_GET, X_SET, X_FREE, X_SER = b"\x08", b"\x28", b"\x48", b"\x68"  # state slot 0 (0x80: 1)


def _x_real(var: int, special: int) -> bytes:
    """fmi2SetReal of one variable (the first Real from table index var) to a special value."""
    return b"\x06\x00" + bytes([var, special]) + b"\x00\x00\x00"


def _x_forge(mode: int, k: int, which: int) -> bytes:
    return X_SER + bytes([0, mode, k, which])


XLIB_SEEDS: dict[str, bytes] = {
    "steps": b"\x00" + X_INIT + X_STEPS16 * 3,
    "init_parts": b"\x00\x61\x00\x00\x00\x80\xc0" + X_STEPS16,
    **{f"instantiate_{how:02x}": bytes([how]) + X_INIT + X_STEP
       for how in (0x05, 0x06, 0x07, 0x08, 0x10, 0x18, 0x20, 0x28, 0x30, 0x38, 0x40, 0x80)},
    "inputs": b"\x00" + X_INIT + X_STEP * 3 + _x_real(0, 4) + _x_real(1, 7) + X_STEP * 3
              + _x_real(0, 10) + X_STEP,
    "hostile_steps": b"\x00" + X_INIT + X_STEP + b"\x22\x06\x42\x08\x62\x09\x09\x22\x0d"
                     b"\x22\x0e\x22\x0b" + X_STEP,
    "states": b"\x00" + X_INIT + X_STEPS16 + X_GET + X_STEPS16 + X_SET + X_STEP + b"\x88\xa8"
              + X_FREE + X_STEP,
    "serialize": b"\x00" + X_INIT + X_STEPS16 + X_GET + X_SER + b"\x01" + X_SER + b"\x03"
                 + X_SER + b"\x07" + X_STEP,
    "forge": b"\x00" + X_INIT + X_STEPS16 + X_GET + _x_forge(2, 3, 5) + _x_forge(2, 40, 11)
             + _x_forge(0, 1, 9) + _x_forge(1, 0, 50) + _x_forge(2, 9, 16) + X_STEP,
    # the findings (fixed): a forged wrong type ([]) and a forged Infinity set with OK in a
    # running state; startTime = NaN taken into a state
    "found_forged": b"\x00" + X_INIT + X_STEPS16 + X_GET
                    + b"".join(_x_forge(2, k, w) for w in (14, 1) for k in range(2, 14)),
    "forged_early": b"\x00" + X_GET + b"".join(_x_forge(2, k, 1) for k in range(2, 14)),
    "found_nan_start": b"\x00" + X_INIT + X_RESET + b"\x70\x07\x07\x07" + X_GET
                       + X_SER + b"\x01",
    "reset": b"\x00" + X_INIT + X_STEPS16 + X_RESET + X_INIT + X_STEP + X_TERM + X_STEP,
    "params": b"\x00" + _x_real(25, 12) + _x_real(6, 2) + X_INIT + X_STEP + X_RESET
              + b"\x06\x00\x19\x0e\x00\x00\x00" + X_INIT + b"\x22\x0e",
    "misc": b"\x00\x0c" + X_INIT + b"\x2c\x4c\x8c\xec\x07\x02\x27\x0b\x47\x0b\x67\x18"
            b"\x87\xfe\x15\x00\x04\x00\x00\x00\x25\x00\x0b\x00\x00\x02\x35\x00\x18\x00"
            b"\x00\x01",
}


def write(folder: Path, seeds: dict[str, bytes]) -> None:
    """Write every seed to ``folder/<name>``."""
    folder.mkdir(parents=True, exist_ok=True)
    for name, data in seeds.items():
        (folder / name).write_bytes(data)


if __name__ == "__main__":
    here = Path(__file__).resolve().parent / "corpus"
    write(here / "seeds", SEEDS)
    write(here / "xlib", XLIB_SEEDS)

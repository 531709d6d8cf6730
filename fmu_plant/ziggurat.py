"""The ziggurat tables of numpy's standard normal, computed, and rendered as C (no FMI, no numpy).

``numpy.random.Generator.standard_normal`` (``random_standard_normal`` in numpy's
``distributions.c``) is Marsaglia & Tsang's ziggurat with 256 strips over the density
``f(x) = exp(-x**2 / 2)`` and a 52-bit uniform ``rabs``: strip ``i`` returns ``rabs * wi[i]``
when ``rabs < ki[i]`` and otherwise tests the wedge against ``fi[i - 1]``, ``fi[i]`` (strip 0,
the base, holds the tail beyond ``r``). This module computes those tables from their definition
and renders them as ``fmu_plant/c/sensor_ziggurat.c`` for the native noise generator
(``fmu_plant/c/sensor_noise.c``)::

    python -m fmu_plant.ziggurat            # (re)write fmu_plant/c/sensor_ziggurat.c
    python -m fmu_plant.ziggurat -o -       # print it
    python -m fmu_plant.ziggurat --check    # exit 1 if the committed file is not current

The recipe, found by experiment against numpy's behaviour (tests/test_sensor_noise.py checks
it: every ``ki`` and ``fi`` entry at its decision boundary with crafted generator states, every
``wi`` through the samples):

* the recurrence from the bottom: ``x[255] = r``,
  ``x[i] = sqrt(-2 log(v / x[i + 1] + f(x[i + 1])))`` for ``i = 254 .. 1``, and the base strip's
  width ``x[0] = v / f(r)`` (its rectangle plus the tail have the area ``v`` of every strip);
* ``wi[i] = x[i] / 2**52``, ``fi[i] = f(x[i])`` with ``fi[0] = 1``,
  ``ki[i] = round(x[i - 1] / x[i] * 2**52)`` (round half to even), ``ki[0]`` with ``r / x[0]``
  and ``ki[1] = 0`` (the top strip has no rectangle);
* in binary64: every step rounded to the nearest double (as numpy's tables were computed),
  with ``exp`` and ``log`` correctly rounded through :mod:`decimal`, so the result does not
  depend on the host's libm;
* ``r = 3.6541528853610087963519472518`` (numpy's ``ziggurat_nor_r``) and
  ``v = 0.004928673233974652``: numpy has no constant for the strip area, its tables imply this
  double (``wi[0]`` and ``wi[254]`` pin it); it is 3.5 units in the last place below the exact
  area for this ``r``, 0.00492867323397465493...;
* one rounding as numpy's tables have it (:data:`NUMPY_ROUNDING`): ``f(x[38])`` lies 0.4983
  units in the last place above a double; the libm that made numpy's tables rounded it up, so
  ``fi[38]`` and, through the recurrence, ``x[37] .. x[1]`` follow that value. Without it
  ``wi[1..37]`` (by 1 to 76 units in the last place), ``fi[1..38]`` and 17 of ``ki[2..38]``
  differ from numpy's, and so do 14 % of the samples.

Computed exactly instead (``arithmetic="exact"``: every step at 60 digits, the entries rounded
once), 239 ``wi`` (by up to 623 units in the last place), 250 ``fi`` and 90 ``ki`` differ from
numpy's: numpy's tables carry the rounding errors of a binary64 run.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from decimal import Context, Decimal, localcontext
from pathlib import Path

__all__ = ["ZIGGURAT_R", "ZIGGURAT_V", "NUMPY_ROUNDING", "C_PATH", "ziggurat_tables",
           "render_c", "main"]

#: numpy's ``ziggurat_nor_r``: the right edge of the base strip, where the tail starts.
ZIGGURAT_R = "3.6541528853610087963519472518"
#: The area of each strip, as numpy's tables imply it (a binary64 value).
ZIGGURAT_V = "0.004928673233974652"
#: Strip index -> units in the last place that numpy's ``fi`` differs from the correctly
#: rounded ``f(x[i])`` (binary64 recipe only).
NUMPY_ROUNDING = {38: +1}
#: The generated C source.
C_PATH = Path(__file__).resolve().parent / "c" / "sensor_ziggurat.c"

_N = 256
_MANTISSA = 2**52
_CTX = Context(prec=60)

Tables = tuple[list[int], list[float], list[float]]


def _binary64_ops() -> tuple[Callable, Callable, Callable, Callable]:
    """(number, exp, log, sqrt) in binary64; exp and log correctly rounded via decimal."""
    def exp(a: float) -> float:
        return float(_CTX.exp(Decimal(a)))

    def log(a: float) -> float:
        return float(_CTX.ln(Decimal(a)))

    return float, exp, log, math.sqrt


def _exact_ops() -> tuple[Callable, Callable, Callable, Callable]:
    """(number, exp, log, sqrt) in decimal at 60 digits."""
    return (lambda s: _CTX.create_decimal(s)), _CTX.exp, _CTX.ln, _CTX.sqrt


def ziggurat_tables(arithmetic: str = "binary64", r: str = ZIGGURAT_R, v: str = ZIGGURAT_V,
                    numpy_rounding: bool = True) -> Tables:
    """The tables ``ki``, ``wi``, ``fi`` (256 entries each) of numpy's normal ziggurat.

    Parameters
    ----------
    arithmetic : {"binary64", "exact"}
        "binary64" rounds every step to the nearest double (the recipe that matches numpy);
        "exact" computes at 60 digits and rounds only the tables' entries.
    r, v : str
        The base strip's right edge and the strip area (decimal strings).
    numpy_rounding : bool
        Apply :data:`NUMPY_ROUNDING` (binary64 only).

    Returns
    -------
    ki : list of int
        The fast-path thresholds on the 52-bit ``rabs`` (uint64).
    wi : list of float
        ``x[i] / 2**52``, the scale from ``rabs`` to ``x``.
    fi : list of float
        ``f(x[i])``, with ``fi[0] = 1``.
    """
    if arithmetic == "binary64":
        num, exp, log, sqrt = _binary64_ops()
    elif arithmetic == "exact":
        num, exp, log, sqrt = _exact_ops()
    else:
        raise ValueError(f"arithmetic: expected 'binary64' or 'exact', got {arithmetic!r}")
    adjust = NUMPY_ROUNDING if arithmetic == "binary64" and numpy_rounding else {}
    with localcontext(_CTX):  # the decimal operators of "exact"
        r_, v_ = num(r), num(v)
        x = [r_] * _N  # x[i]: the outer edge of strip i
        f = [exp(-(r_ * r_) / 2)] * _N  # f[i] = f(x[i])
        for i in range(_N - 2, 0, -1):
            x[i] = sqrt(-2 * log(v_ / x[i + 1] + f[i + 1]))
            f[i] = _ulps(exp(-(x[i] * x[i]) / 2), adjust.get(i, 0))
        x[0] = v_ / f[_N - 1]
        ratios = [x[_N - 1] / x[0], 0] + [x[i - 1] / x[i] for i in range(2, _N)]
        ki = [round(q * _MANTISSA) for q in ratios]  # round half to even (float or Decimal)
        wi = [float(xi / _MANTISSA) for xi in x]
        fi = [1.0] + [float(fi) for fi in f[1:]]
    return ki, wi, fi


def _ulps(a: float, n: int) -> float:
    """``a`` moved by ``n`` units in the last place."""
    for _ in range(abs(n)):
        a = math.nextafter(a, math.copysign(math.inf, n))
    return a


def _rows(items: Sequence[str], per_row: int) -> str:
    return ",\n".join("    " + ", ".join(items[k:k + per_row])
                      for k in range(0, len(items), per_row))


def render_c() -> str:
    """The C source of the tables (``fmu_plant/c/sensor_ziggurat.c``)."""
    ki, wi, fi = ziggurat_tables()
    r = float(ZIGGURAT_R)
    inv_r = float(1 / _CTX.create_decimal(ZIGGURAT_R))
    return f"""\
/* sensor_ziggurat.c - the ziggurat tables of numpy's Generator.standard_normal (256 strips),
 * computed by fmu_plant/ziggurat.py (see its docstring for the recipe).
 * generated by python -m fmu_plant.ziggurat; do not edit. */
#include "sensor_ziggurat.h"

/* numpy's ziggurat_nor_r and ziggurat_nor_inv_r */
const double sensor_zig_r = {r!r};
const double sensor_zig_inv_r = {inv_r!r};

/* numpy's ki_double: rabs < ki[idx] takes the fast path */
const uint64_t sensor_zig_ki[256] = {{
{_rows([f"UINT64_C(0x{k:016X})" for k in ki], 3)}
}};

/* numpy's wi_double: x = rabs * wi[idx] */
const double sensor_zig_wi[256] = {{
{_rows([repr(w) for w in wi], 3)}
}};

/* numpy's fi_double: the density at the strips' edges */
const double sensor_zig_fi[256] = {{
{_rows([repr(f) for f in fi], 3)}
}};
"""


def main(argv: Sequence[str] | None = None) -> int:
    """Write (or print, or check) ``fmu_plant/c/sensor_ziggurat.c``; the exit status."""
    parser = argparse.ArgumentParser(prog="python -m fmu_plant.ziggurat",
                                     description="Render numpy's ziggurat tables as C.")
    parser.add_argument("-o", "--output", default=str(C_PATH),
                        help="where to write the C source ('-': standard output)")
    parser.add_argument("--check", action="store_true",
                        help="only compare with the output file; exit 1 if it differs")
    args = parser.parse_args(argv)
    text = render_c()
    if args.output == "-":
        sys.stdout.write(text)
        return 0
    out = Path(args.output)
    if args.check:
        current = out.read_text(encoding="utf-8") if out.exists() else None
        print(f"{out}: {'up to date' if current == text else 'differs from the tables'}")
        return 0 if current == text else 1
    out.write_text(text, encoding="utf-8", newline="\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

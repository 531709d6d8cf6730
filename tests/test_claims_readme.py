"""The README's table of the paper study and the numbers of its text, recomputed.

``cosim paper`` (20 s, h = 1 ms, printed plant, steady state from 5 s) is run in-process (the
FMUs give the same numbers bit for bit, tested elsewhere). Every metric cell of the README's
table must equal the measured value rounded to the digits printed (|measured - printed| <= half a
unit of the last printed digit); the ratios quoted in the text likewise. The table is read from
README.md itself, so a change of either shows here.
"""

from __future__ import annotations

import math
import re
from decimal import Decimal
from pathlib import Path

import numpy as np
import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
COLUMNS = ("rms_e", "rms_e_ss", "max_e_ss", "iae", "tv_u_per_s_ss", "peak_u", "chattering_ss")
RUNS = ("IT2-AFSTC", "FSTC", "FSMC", "FSTC-high", "FSMC-high")


def readme_table() -> dict[str, dict[str, list[str]]]:
    """run -> metric -> the two printed strings, from the table under "## The paper's study"."""
    text = README.read_text()
    section = text[text.index("## The paper's study"):]
    section = section[:section.index("\n## ", 5)]
    lines = [ln for ln in section.splitlines() if ln.startswith("| ")]
    header = [c.strip() for c in lines[0].strip("|").split("|")]
    assert header[0] == "run" and [h.split(" ")[0] for h in header[1:8]] == list(COLUMNS), header
    out = {}
    for ln in lines[2:]:
        cells = [c.strip() for c in ln.strip("|").split("|")]
        out[cells[0]] = {k: [v.strip() for v in cells[i + 1].split(",")]
                         for i, k in enumerate(COLUMNS)}
    assert tuple(out) == RUNS, list(out)
    return out


def half_unit(printed: str) -> float:
    """Half a unit of the last digit printed: '0.00934' -> 5e-6, '25' -> 0.5, '1.77e+03' -> 5."""
    exp = Decimal(printed).as_tuple().exponent
    return 0.5 * 10.0 ** exp


def agrees(measured: float, printed: str) -> bool:
    return abs(measured - float(printed)) <= half_unit(printed) * (1 + 1e-9)


@pytest.fixture(scope="module")
def study():
    """Metrics of the five runs over 20 s (window from 5 s), and over the 6 s and 8 s horizons
    of the text (window from 3 s; a run of T s is the first T / h rows of the 20 s run: the
    loop is causal)."""
    from cosim.study.experiments import PAPER_RUNS, run_paper_trajectories
    from cosim.study.metrics import compute_metrics

    trajs = run_paper_trajectories(t_end=20.0, runs=PAPER_RUNS)
    out = {}
    for t_end, ss_start in ((6.0, 3.0), (8.0, 3.0), (20.0, 5.0)):
        n = round(t_end / 1e-3)
        out[t_end] = {}
        for name, tr in trajs.items():
            assert tr.status == "ok" and len(tr) == 20000, (name, tr.status, len(tr))
            out[t_end][name] = compute_metrics(tr.time[:n], tr.e[:n], tr.u[:n], tr.h, ss_start)
    return out


def test_every_cell_of_the_readme_table(study):
    table = readme_table()
    wrong = []
    for run, cols in table.items():
        for key, printed in cols.items():
            for j, (p, m) in enumerate(zip(printed, study[20.0][run][key], strict=True), 1):
                if not agrees(m, p):
                    wrong.append(f"{run} {key}[{j}]: README {p}, measured {m:.6g}")
    assert not wrong, "README table cells that do not match the run:\n" + "\n".join(wrong)


def test_ratios_quoted_in_the_text(study):
    m = study[20.0]
    tv = [m["FSMC"]["tv_u_per_s_ss"][j] / m["FSTC"]["tv_u_per_s_ss"][j] for j in range(2)]
    assert agrees(tv[0], "34") and agrees(tv[1], "5.8"), tv  # "varies 34x and 5.8x more"
    # "about 10x lower steady-state RMS error than either baseline" (per joint, 8x-20x)
    for base in ("FSTC", "FSMC"):
        r = [m[base]["rms_e_ss"][j] / m["IT2-AFSTC"]["rms_e_ss"][j] for j in range(2)]
        assert all(8.0 <= x <= 23.0 for x in r), (base, r)
    # "chattering index about 5x FSTC's, peak torque about twice the others'" (joint 1)
    ch = m["IT2-AFSTC"]["chattering_ss"][0] / m["FSTC"]["chattering_ss"][0]
    assert 4.0 <= ch <= 6.0, ch
    peak = [m["IT2-AFSTC"]["peak_u"][0] / m[o]["peak_u"][0] for o in RUNS[1:]]
    assert all(1.7 <= x <= 2.4 for x in peak), peak
    # "not smoother than FSTC's": IT2-AFSTC's chattering index above FSTC's on both joints
    assert all(a > b for a, b in zip(m["IT2-AFSTC"]["chattering_ss"], m["FSTC"]["chattering_ss"]))


def test_the_joint_2_chattering_ratio_depends_on_the_horizon(study):
    """README: "at 6 s the FSMC/FSTC ratio is 1.8, at 8 s 8.0" (tv_u_per_s_ss, joint 2, the
    window from 3 s as in tests/test_study_paper.py; joint 1: 6.1 and 7.4)."""
    for t_end, printed in ((6.0, "1.8"), (8.0, "8.0")):
        m = study[t_end]
        r = m["FSMC"]["tv_u_per_s_ss"][1] / m["FSTC"]["tv_u_per_s_ss"][1]
        assert agrees(r, printed), (t_end, r)
        r1 = m["FSMC"]["tv_u_per_s_ss"][0] / m["FSTC"]["tv_u_per_s_ss"][0]
        assert agrees(r1, {6.0: "6.1", 8.0: "7.4"}[t_end]), (t_end, r1)


def test_half_unit_reads_the_printed_precision():
    assert half_unit("0.00934") == pytest.approx(5e-6)
    assert half_unit("25") == 0.5 and half_unit("1.77e+03") == pytest.approx(5.0)
    assert agrees(0.009344, "0.00934") and not agrees(0.009346, "0.00934")
    assert not agrees(math.nan, "1") and agrees(float(np.float64(13.84)), "13.8")
    assert re.fullmatch(r"\d", "7")


@pytest.mark.fmu
def test_the_delay_a_jacobi_host_adds(study, tmp_path):
    """README "The delay a Jacobi host adds" (``cosim paper --algorithm jacobi``, 20 s), run as
    that command runs it (each run's SSP under the master, Jacobi) through the native FMUs,
    which give the pythonfmu FMUs' numbers (``test_native_paper``) in a tenth of the time."""
    from _native_support import native_fmus

    from cosim.engine.master import Master
    from cosim.study.experiments import PAPER_RUNS
    from cosim.study.metrics import compute_metrics
    from cosim.study.paper_fmu import trajectory_from_result, write_run_ssp

    runs = tuple(r for r in PAPER_RUNS if r.name in ("IT2-AFSTC", "FSTC", "FSMC", "FSMC-high"))
    jac, gs = {}, study[20.0]
    for run in runs:
        ssp = write_run_ssp(tmp_path, run, native_fmus() / "native", 20.0)
        res = Master(ssp, step=run.h, algorithm="jacobi").run(stop_time=20.0, quiet=True)
        tr = trajectory_from_result(run.name, res, run.h, 20.0)
        assert res.ok and len(tr) == 20000, run.name
        jac[run.name] = compute_metrics(tr.time, tr.e, tr.u, tr.h, 5.0)
    it2 = jac["IT2-AFSTC"]
    assert agrees(it2["rms_e_ss"][0], "0.0167") and agrees(it2["rms_e_ss"][1], "0.00646"), it2
    rise = it2["rms_e_ss"][0] / gs["IT2-AFSTC"]["rms_e_ss"][0] - 1.0
    assert agrees(100 * rise, "79"), rise
    assert agrees(it2["max_e_ss"][0], "0.0766"), it2["max_e_ss"]
    for base in ("FSTC", "FSMC"):  # "the baselines' errors change by under 1 %"
        for key in ("rms_e", "rms_e_ss"):
            for j in range(2):
                change = abs(jac[base][key][j] / gs[base][key][j] - 1.0)
                assert change < 0.01, (base, key, j, change)
    tv = jac["FSMC"]["tv_u_per_s_ss"]
    assert agrees(tv[0], "147") and agrees(tv[1], "14.2"), tv
    assert agrees(jac["FSMC-high"]["tv_u_per_s_ss"][0], "791"), jac["FSMC-high"]
    ratio = tv[1] / jac["FSTC"]["tv_u_per_s_ss"][1]
    assert agrees(ratio, "3.5"), ratio

"""Golden numbers of a short paper study: computing them, comparing, regenerating.

The golden file ``tests/golden/paper_2s.json`` holds the metrics of :mod:`cosim.metrics`
(every key, both joints) of the five paper runs (DESIGN.md section 3) over 2 s with the
steady-state window from 1 s, run in-process (the FMUs give the same numbers bit for bit).
``tests/test_golden.py`` recomputes them and names every number that moved.

Regenerate (after a change that is meant to move the numbers; review the diff it prints)::

    .venv/bin/python tests/golden_runs.py regenerate
    .venv/bin/python tests/golden_runs.py check        # print what moved, exit 1 if anything
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
from pathlib import Path

GOLDEN_DIR = Path(__file__).resolve().parent / "golden"
PAPER_GOLDEN = GOLDEN_DIR / "paper_2s.json"
T_END = 2.0
SS_START = 1.0
RTOL = 1e-9
METRIC_KEYS = ("rms_e", "rms_e_ss", "max_e_ss", "iae", "tv_u", "tv_u_per_s_ss", "peak_u",
               "chattering_ss")
RUN_NAMES = ("IT2-AFSTC", "FSTC", "FSMC", "FSTC-high", "FSMC-high")
REGENERATE = ".venv/bin/python tests/golden_runs.py regenerate"


def compute_paper_metrics() -> dict[str, dict[str, list[float]]]:
    """Run the five paper runs in-process (2 s, window from 1 s); run -> metric -> joints."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from cosim.study.experiments import run_paper_in_process

    with tempfile.TemporaryDirectory(prefix="golden_") as d:
        res = run_paper_in_process(d, t_end=T_END, ss_start=SS_START, figures=False, csv=False)
    out = {}
    for name in RUN_NAMES:
        m = res["metrics"][name]
        if m.get("status") != "ok":
            raise RuntimeError(f"paper run {name}: status {m.get('status')!r} ({m.get('error')})")
        out[name] = {k: [float(v) for v in m[k]] for k in METRIC_KEYS}
    return out


def load_golden(path: Path = PAPER_GOLDEN) -> dict:
    return json.loads(path.read_text())


def moved(old: dict, new: dict, rtol: float = RTOL) -> list[str]:
    """One line per number that differs beyond ``rtol`` (or is missing, extra or non-finite):
    ``run R, metric M, joint J: old X, new Y (relative change D)``."""
    lines = []
    for run in sorted(set(old) | set(new)):
        if run not in new or run not in old:
            where = "missing from the new results" if run not in new else "not in the golden file"
            lines.append(f"run {run}: {where}")
            continue
        for key in sorted(set(old[run]) | set(new[run])):
            if key not in new[run] or key not in old[run]:
                where = "new results" if key not in new[run] else "golden file"
                lines.append(f"run {run}, metric {key}: missing from the {where}")
                continue
            a, b = old[run][key], new[run][key]
            if len(a) != len(b):
                lines.append(f"run {run}, metric {key}: {len(a)} joints in the golden file, "
                             f"{len(b)} now")
                continue
            for j, (x, y) in enumerate(zip(a, b), 1):
                finite = math.isfinite(x) and math.isfinite(y)
                if finite and abs(y - x) <= rtol * abs(x):
                    continue
                rel = abs(y - x) / abs(x) if finite and x != 0 else math.inf
                lines.append(f"run {run}, metric {key}, joint {j}: old {x!r}, new {y!r} "
                             f"(relative change {rel:.3g}, tolerance {rtol:g})")
    return lines


def _main(argv: list[str]) -> int:
    if argv[:1] == ["regenerate"]:
        new = compute_paper_metrics()
        if PAPER_GOLDEN.is_file():
            for line in moved(load_golden()["metrics"], new):
                print("moved:", line)
        GOLDEN_DIR.mkdir(exist_ok=True)
        doc = {"what": "cosim.metrics of the five paper runs, in-process, printed plant, "
                       "h = 1e-3", "t_end": T_END, "ss_start": SS_START, "rtol": RTOL,
               "regenerate": REGENERATE, "metrics": new}
        PAPER_GOLDEN.write_text(json.dumps(doc, indent=1) + "\n")
        print(f"wrote {PAPER_GOLDEN}")
        return 0
    if argv[:1] == ["check"]:
        lines = moved(load_golden()["metrics"], compute_paper_metrics())
        for line in lines:
            print("moved:", line)
        print("golden numbers hold" if not lines else f"{len(lines)} numbers moved")
        return 1 if lines else 0
    print(__doc__)
    return 2


if __name__ == "__main__":
    raise SystemExit(_main(sys.argv[1:]))

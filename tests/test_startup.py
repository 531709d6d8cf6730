"""``cosim`` starts without the rooms' heavy modules: building the parser (``cosim --help``)
imports no simulation, plotting, campaign or model code (the speed itself is measured in
``python -m bench --only startup``, against ``python -c pass`` and ``import fmpy``)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: Top-level packages (or modules) the parser must not import.
HEAVY = ("scipy", "matplotlib", "dask", "distributed", "tqdm", "fmpy", "pythonfmu", "lxml",
         "fmu_controller", "fmu_plant", "fmu_export", "cosim.engine.master",
         "cosim.study.experiments", "cosim.study.paper_fmu", "cosim.study.plots",
         "cosim.campaign.execute", "cosim.campaign.spec")
COMMANDS = ("paper", "run", "validate", "plot", "connect", "sweep", "crosscheck", "fmi-cross-check")


def _modules_after(code: str) -> list[str]:
    probe = (f"import sys\n{code}\nimport json\n"
             "print(json.dumps(sorted(sys.modules)))")
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _heavy(mods: list[str]) -> list[str]:
    return [m for m in mods if any(m == h or m.startswith(h + ".") for h in HEAVY)]


def test_building_the_parser_imports_no_heavy_module():
    mods = _modules_after("from cosim.cli import build_parser\nbuild_parser()")
    assert "cosim.cli" in mods and "argparse" in mods
    assert _heavy(mods) == []


def test_the_probe_sees_a_heavy_import():  # the check above can fail
    mods = _modules_after("import cosim.study.experiments")
    assert "cosim.study.experiments" in _heavy(mods) and "fmu_plant" in _heavy(mods)


def test_cosim_help_lists_every_command():
    proc = subprocess.run([sys.executable, "-m", "cosim", "--help"], capture_output=True,
                          text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr
    for cmd in COMMANDS:
        assert cmd in proc.stdout, cmd


def test_each_subcommand_help_builds():
    from cosim.cli import build_parser

    parser = build_parser()
    for cmd in COMMANDS:
        try:
            parser.parse_args([cmd, "--help"])
        except SystemExit as e:
            assert e.code == 0, cmd

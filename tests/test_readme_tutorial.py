"""The README's tutorial "Your own plant: a tutorial" runs exactly as written (issue 20).

The project is put into a fresh temporary folder (with a space and a non-ASCII character in its
name) as a user who cloned it has it: ``examples/`` copied (the commands write into
``examples/my_plant/build/``), every other entry of the repository linked; the ``bash`` blocks
of the section are then executed in order by ``bash -e`` from that folder with this venv's
``bin`` first on ``PATH`` (``python``, ``pythonfmu`` and ``cosim`` are the venv's), so the
README cannot drift from what the commands do. Each block's wall time is printed (``-s``).
"""

from __future__ import annotations

import json
import os
import re
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
TITLE = "## Your own plant: a tutorial"
#: repository entries a clone does not have (outputs, caches, environments)
NOT_CLONED = {".git", "dist", "out", "results", "build", "examples", "__pycache__",
              ".pytest_cache", ".ruff_cache", ".hypothesis"}
BUILD = Path("examples/my_plant/build")


def tutorial_section() -> str:
    """The README text from the tutorial's title to the next ``## `` title."""
    text = README.read_text(encoding="utf-8")
    start = text.index(TITLE)
    end = text.find("\n## ", start + len(TITLE))
    return text[start:end if end >= 0 else len(text)]


def blocks(section: str, lang: str) -> list[str]:
    """The fenced code blocks of ``lang`` (``""``: no language) in ``section``, in order."""
    found, current, open_lang = [], [], None
    for line in section.splitlines(keepends=True):
        if line.startswith("```"):
            if open_lang is None:
                open_lang, current = line[3:].strip(), []
                continue
            if open_lang == lang:
                found.append("".join(current))
            open_lang = None
        elif open_lang is not None:
            current.append(line)
    return found


def clone(home: Path) -> None:
    """What a user who cloned the project has in ``home``."""
    home.mkdir(parents=True)
    for entry in ROOT.iterdir():
        if entry.name in NOT_CLONED or entry.name.startswith(".venv") or \
                entry.name.endswith(".egg-info"):
            continue
        (home / entry.name).symlink_to(entry)
    shutil.copytree(ROOT / "examples", home / "examples",
                    ignore=shutil.ignore_patterns("build", "__pycache__"))


def test_the_section_has_every_step():
    section = tutorial_section()
    commands = "\n".join(blocks(section, "bash"))
    for step in ("pythonfmu build", "build_fmus.py --config", "cosim validate",
                 "cosim connect", "--dry-run", "cosim run", "cosim plot", "--overlay",
                 "cosim sweep", "cosim crosscheck"):
        assert step in commands, step
    # the spec shown is the spec shipped (after its comment header)
    spec = (ROOT / "examples" / "my_plant" / "campaign.toml").read_text(encoding="utf-8")
    shown = blocks(section, "toml")[0]
    assert spec.endswith(shown)
    assert all(not ln.strip() or ln.startswith("#") for ln in spec[:-len(shown)].splitlines())


def _check(block: str, proc: subprocess.CompletedProcess, home: Path, section: str) -> None:
    """What each step must have produced, beyond its exit status 0."""
    out = proc.stdout
    if "cosim validate" in block:
        assert f"{BUILD / 'Pendulum.fmu'}: OK\n" in out, out  # clean: no warning
        assert "warning" not in out
    if "--dry-run" in block:
        example = blocks(section, "")[0].splitlines()
        assert out.splitlines()[0] == example[0]
        shown = [ln for ln in example if " -> " in ln]
        assert len(shown) == 6
        for line in shown:
            assert line in out.splitlines(), (line, out)
        assert "dry run: nothing written" in out
        assert not (home / BUILD / "pendulum.ssp").exists()
    elif "cosim connect" in block:
        assert (home / BUILD / "pendulum.ssp").is_file()
        assert "parameter Plant.theta0 = 0.2" in out
    if "cosim run" in block:
        meta = json.loads((home / "out/my_plant/result.json").read_text())
        assert meta["status"] == "ok" and meta["rows"] == 1001
    if "cosim plot" in block:
        assert (home / "out/my_plant/overlay.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    if "cosim sweep" in block:
        rows = (home / "out/my_plant_mass/results.csv").read_text().splitlines()
        assert len(rows) == 3 and all(",bounded," in r for r in rows[1:]), rows
        assert (home / "out/my_plant_mass/report.md").is_file()
    if "cosim crosscheck" in block:
        assert re.search(r"^\| fmpy-container \| jacobi \| ok \| 0 \|", out, re.M), out


def test_every_command_of_the_tutorial_runs_as_written(tmp_path):
    section = tutorial_section()
    home = tmp_path / "my clone ü"
    clone(home)
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}"
                                 f"{os.environ.get('PATH', '')}"}
    env.pop("PYTHONPATH", None)
    times = []
    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    for block in blocks(section, "bash"):
        t0 = time.perf_counter()
        proc = subprocess.run(["bash", "-e", "-o", "pipefail", "-c", block], cwd=home, env=env,
                              capture_output=True, text=True, timeout=600)
        times.append((block.strip().splitlines()[0][:60], time.perf_counter() - t0))
        assert proc.returncode == 0, f"{block}\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
        _check(block, proc, home, section)
    t0 = time.perf_counter()
    _tune_the_tutorial_plant(home, env)
    times.append(("cosim tune examples/my_plant/tune.toml (shortened)", time.perf_counter() - t0))
    cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    for cmd, wall in times:
        print(f"{wall:6.2f} s  {cmd}")
    print(f"children CPU: {cpu1.ru_utime + cpu1.ru_stime - cpu0.ru_utime - cpu0.ru_stime:.1f} s")


def _tune_the_tutorial_plant(home: Path, env: dict[str, str]) -> None:
    """The README's tuning of the tutorial's pendulum ("Tuning: cosim tune", its own plant),
    the command as documented on the tutorial's SSP, with the spec's horizon and draws cut
    (0.5 s, 1 draw, 1 validation draw) and ``--trials 2 --workers 1``: the spec's relative
    paths, the TOML controller and TOML baseline built native, the SSP's controller swapped."""
    text = (README.read_text(encoding="utf-8").split("## Tuning: `cosim tune`")[1]
            .split("\n## ")[0])
    command = "cosim tune examples/my_plant/tune.toml --out out/pendulum_tune --workers 2"
    assert f"`{command}`" in text
    shortened(home / "examples/my_plant/tune.toml")
    proc = subprocess.run(command.replace("--workers 2", "--workers 1 --trials 2 --quiet")
                          .split(), cwd=home, env=env, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    out = home / "out/pendulum_tune"
    rows = (out / "trials.csv").read_text().splitlines()
    assert len(rows) == 3 and all(",COMPLETE," in r for r in rows[1:]), rows
    assert "fstc.toml" in (out / "report.md").read_text()
    assert (out / "fmus" / "native").is_dir()  # the TOMLs built native
    assert "[controller]" in (out / "best.toml").read_text()


def shortened(spec: Path) -> None:
    """Cut a tuning spec's horizon and draws (0.5 s, 1 draw, 1 validation draw) in place."""
    short = {"stop_time": "0.5", "ss_start": "0.25", "draws": "1", "validation_draws": "1"}
    lines = []
    for ln in spec.read_text().splitlines():
        key = ln.split("=")[0].strip()
        lines.append(f"{key} = {short[key]}" if "=" in ln and key in short else ln)
    spec.write_text("\n".join(lines) + "\n")

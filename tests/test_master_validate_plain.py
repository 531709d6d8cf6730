"""Issue 20: ``cosim validate`` on a plain pythonfmu plant (written as a user writes one, no
declared dependencies, no InitialUnknowns) passes with warnings that say how to fix what is
missing, and the plant runs; what does break a run is still a problem (exit 1)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from cosim.cli import main as cli
from cosim.engine.master import Master
from cosim.engine.ssp import Connection, System
from cosim.engine.validate import validate_fmu

PLANT = textwrap.dedent('''
    from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


    class MyPlant(Fmi2Slave):
        """x' = -a x + u, forward Euler over the communication step."""

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.u, self.x, self.a = 0.0, 1.0, 2.0
            self.register_variable(Real("u", causality=Fmi2Causality.input,
                                        variability=Fmi2Variability.continuous))
            self.register_variable(Real("x", causality=Fmi2Causality.output,
                                        variability=Fmi2Variability.continuous))
            self.register_variable(Real("a", causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))

        def do_step(self, current_time, step_size):
            self.x += step_size * (-self.a * self.x + self.u)
            return True
''')


@pytest.fixture(scope="module")
def plant(tmp_path_factory):
    d = tmp_path_factory.mktemp("user_plant")
    (d / "my_plant.py").write_text(PLANT)
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", "my_plant.py", "-d", "."],
                   cwd=d, check=True, capture_output=True, text=True, timeout=300)
    return d / "MyPlant.fmu"


def test_plain_pythonfmu_plant_validates_with_warnings_and_fixes(plant, capsys):
    problems = validate_fmu(plant)
    assert problems and all(p.severity == "warning" for p in problems), problems
    text = "\n".join(map(str, problems))
    assert "output(s) x without dependencies" in text
    assert "neither initial=\"exact\" nor listed in InitialUnknowns" in text
    assert text.count("fix: pythonfmu 0.7") == 2  # the fix names the tool the user used
    assert "[fmpy] warning: ModelStructure/InitialUnknowns" in text
    assert cli(["validate", str(plant)]) == 0
    out = capsys.readouterr().out
    assert f"{plant}: OK (" in out and "problem" not in out


def test_the_warned_plant_runs_correctly(plant):
    system = System(name="p", components={"P": plant}, parameters={"P.a": 2.0})
    r = Master(system, step=0.01).run(stop_time=1.0)
    assert r.ok
    np.testing.assert_allclose(r.data["P.x"], (1 - 0.02) ** np.arange(101), rtol=1e-12)


def test_what_breaks_a_run_is_still_a_problem(plant, tmp_path, capsys):
    import zipfile

    broken = tmp_path / "NoBinary.fmu"
    with zipfile.ZipFile(plant) as src, zipfile.ZipFile(broken, "w") as dst:
        for item in src.infolist():
            if not item.filename.startswith("binaries/"):
                dst.writestr(item, src.read(item))
    assert cli(["validate", str(broken)]) == 1
    assert "problem(s)" in capsys.readouterr().out


def test_a_user_feeding_the_plant_from_a_source_gets_the_plant_after_it(plant,
                                                                     tmp_path_factory):
    from fmus.build_test_fmus import build_all

    fmus = build_all(tmp_path_factory.getbasetemp() / "master_test_fmus")
    system = System(name="p", components={"P": plant, "S": fmus["Sampler"]},
                    connections=[Connection("S", "y", "P", "u"),
                                 Connection("P", "x", "S", "u")])
    m = Master(system, step=0.01)
    assert m.order == ("S", "P")  # sampled-data source first, no false algebraic loop
    assert m.run(stop_time=0.1).ok

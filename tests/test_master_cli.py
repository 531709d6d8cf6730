"""CLI subcommands run / validate / plot (through cosim.engine.commands's parsers)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from fmus.build_test_fmus import build_all

from cosim.cli import main
from cosim.engine.results import read_result
from cosim.engine.ssp import Connection, System, write_ssp


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    return build_all(tmp_path_factory.getbasetemp() / "master_test_fmus")


def cli(argv):
    """The ``cosim`` entry point itself (run, validate and plot are wired there)."""
    return main(argv)


@pytest.fixture()
def ssp(fmus, tmp_path):
    system = System(name="c", components={"Src": fmus["Ramp"], "A": fmus["Feedthrough"],
                                           "D": fmus["CDahlquist"]},
                    connections=[Connection("Src", "y", "A", "u"), Connection("A", "y", "D", "u")])
    return write_ssp(tmp_path / "c.ssp", system)


def test_run_writes_results(ssp, tmp_path, capsys):
    out = tmp_path / "out"
    code = cli(["run", str(ssp), "--stop-time", "1", "--step", "0.1", "--param", "A.gain=2",
                "--algorithm", "jacobi", "--order", "Src,A,D", "--out", str(out), "--quiet"])
    assert code == 0
    d = read_result(out / "result.csv")
    np.testing.assert_allclose(d["A.y"][1:], 2 * d["Src.y"][:-1])
    meta = json.loads((out / "result.json").read_text())
    assert meta["status"] == "ok" and meta["algorithm"] == "jacobi"
    assert (out / "result.npz").is_file()


def test_run_errors_are_one_line(ssp, tmp_path, capsys):
    code = cli(["run", str(ssp), "--stop-time", "1", "--step", "0.1", "--param", "A.nope=1",
                "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("cosim run: error: parameter A.nope") and "Traceback" not in err
    code = cli(["run", str(tmp_path / "missing.ssp"), "--step", "0.1", "--out", str(tmp_path)])
    assert code == 2 and "no such file" in capsys.readouterr().err
    with pytest.raises(Exception, match="no variable"):
        cli(["run", str(ssp), "--stop-time", "1", "--step", "0.1", "--param", "A.nope=1",
             "--out", str(tmp_path / "o"), "--debug"])


def test_failed_run_exits_nonzero_and_keeps_rows(fmus, tmp_path, capsys):
    system = System(name="f", components={"F": fmus["Faulty"]},
                    parameters={"F.mode": 0, "F.t_fail": 0.3})
    p = write_ssp(tmp_path / "f.ssp", system)
    code = cli(["run", str(p), "--stop-time", "1", "--step", "0.1", "--out", str(tmp_path / "o"),
                "--quiet"])
    err = capsys.readouterr().err
    assert code == 1 and "component F" in err and "Discard" in err
    assert len(read_result(tmp_path / "o" / "result.npz")) == 4


def test_validate_and_plot(fmus, ssp, tmp_path, capsys):
    assert cli(["validate", str(fmus["CDahlquist"])]) == 0
    assert "OK" in capsys.readouterr().out
    assert cli(["validate", str(fmus["Ramp"])]) == 0  # pythonfmu: no InitialUnknowns: warned
    out = capsys.readouterr().out
    assert "[fmpy] warning: ModelStructure/InitialUnknowns" in out
    assert "warning: y: Real output without a unit" in out
    bad = tmp_path / "bad.fmu"
    bad.write_bytes(b"junk")
    assert cli(["validate", str(bad)]) == 1
    cli(["run", str(ssp), "--stop-time", "1", "--step", "0.1", "--out", str(tmp_path / "r"),
         "--quiet"])
    assert cli(["plot", str(tmp_path / "r" / "result.csv"), "D.x", "A.y"]) == 0
    png = tmp_path / "r" / "result.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert cli(["plot", str(tmp_path / "r" / "result.csv"), "nope"]) == 2

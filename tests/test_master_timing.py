"""Order and delays: a sampled-data block (discrete output, no feedthrough) steps before a
user-written plant that declares no dependencies; the order and every delayed connection are
reported, a sampled-data output reaching its consumer late is a warning."""

from __future__ import annotations

import numpy as np
import pytest
from fmus.build_test_fmus import build_all

from cosim.cli import main
from cosim.engine.master import Master
from cosim.engine.ssp import Connection, System, write_ssp


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return build_all(tmp_path_factory.getbasetemp() / "master_test_fmus")


def loop(fmus) -> System:
    # the plant is declared first: a declaration-order or plant-first master would delay y
    return System(name="sampled", components={"Plant": fmus["UserPlant"],
                                               "Sampler": fmus["Sampler"]},
                  connections=[Connection("Plant", "x", "Sampler", "u"),
                               Connection("Sampler", "y", "Plant", "u")],
                  parameters={"Sampler.gain": -2.0, "Plant.x0": 1.0}, stop_time=0.5)


def test_sampled_data_block_goes_first_and_adds_no_delay(fmus):
    m = Master(loop(fmus), step=0.01)
    assert m.order == ("Sampler", "Plant")
    assert m.delayed_connections() == []
    report = m.timing_report()
    assert report[0] == "order (gauss-seidel): Sampler, Plant" and "delays: none" in report
    d = m.run().data
    # no delay: the plant's u over [t_k, t_k+1] is gain * x(t_k)
    assert np.array_equal(d["Sampler.y"][1:], -2.0 * d["Plant.x"][:-1])


def test_a_late_sampled_output_is_a_warning(fmus):
    m = Master(loop(fmus), step=0.01, order=["Plant", "Sampler"])
    (c, kind), = m.delayed_connections()
    assert (c.start, c.end, kind) == ("Sampler.y", "Plant.u", "sampled")
    warn = [ln for ln in m.timing_report() if ln.startswith("warning:")]
    assert len(warn) == 1 and "Sampler.y -> Plant.u" in warn[0] and "late" in warn[0]
    fast = Master(loop(fmus), step=0.01).run().data
    slow = m.run().data
    assert np.max(np.abs(fast["Plant.x"] - slow["Plant.x"])) > 1e-6  # the delay shows
    jac = Master(loop(fmus), step=0.01, algorithm="jacobi")
    assert [(c.start, k) for c, k in jac.delayed_connections()] == [("Sampler.y", "sampled")]


def test_cosim_run_prints_order_and_warns(fmus, tmp_path, capsys):
    ssp = write_ssp(tmp_path / "s.ssp", loop(fmus))
    assert main(["run", str(ssp), "--step", "0.01", "--out", str(tmp_path / "a")]) == 0
    cap = capsys.readouterr()
    assert "order (gauss-seidel): Sampler, Plant" in cap.out and "warning" not in cap.err
    assert main(["run", str(ssp), "--step", "0.01", "--order", "Plant,Sampler",
                 "--out", str(tmp_path / "b")]) == 0
    cap = capsys.readouterr()
    assert "warning: Sampler.y -> Plant.u carries a one-period delay" in cap.err

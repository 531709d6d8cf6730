"""``cosim plot --overlay`` (issue 20): each output over its reference, the error beside it,
as a PNG; outputs pair with references by name (``Comp.NAME[i]`` with ``X.NAME_ref[i]``)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from cosim.cli import main as cli  # noqa: E402
from cosim.engine.plot import overlay_figure, reference_pairs  # noqa: E402
from cosim.engine.results import read_result, write_csv  # noqa: E402

PNG = b"\x89PNG\r\n\x1a\n"
COLUMNS = ("Controller.u[1]", "Plant.q[1]", "Plant.q[2]", "Plant.theta",
           "Reference.q_ref[1]", "Reference.q_ref[2]", "Reference.dq_ref[1]")


@pytest.fixture
def result(tmp_path):
    t = np.linspace(0.0, 1.0, 101)
    data = np.zeros(t.size, dtype=[("time", float)] + [(c, float) for c in COLUMNS])
    data["time"] = t
    data["Reference.q_ref[1]"], data["Reference.q_ref[2]"] = np.sin(t), np.cos(t)
    data["Plant.q[1]"], data["Plant.q[2]"] = np.sin(t) + 0.1 * t, np.cos(t) - 0.2
    data["Plant.theta"] = t
    return write_csv(tmp_path / "result.csv", data)


def test_outputs_pair_with_their_references_by_name():
    names = list(COLUMNS)
    assert reference_pairs(names) == [("Plant.q[1]", "Reference.q_ref[1]"),
                                      ("Plant.q[2]", "Reference.q_ref[2]")]
    assert reference_pairs(names, ["Plant.q[2]"]) == [("Plant.q[2]", "Reference.q_ref[2]")]
    with pytest.raises(ValueError, match=r"'Plant.theta' has no recorded reference .*"
                                         r"outputs with one: Plant.q\[1\], Plant.q\[2\]"):
        reference_pairs(names, ["Plant.theta"])
    assert reference_pairs(["A.x", "B.y_ref"]) == []


def test_the_overlay_figure_has_an_overlay_and_an_error_axis_per_pair(result):
    data = read_result(result)
    fig = overlay_figure(data, reference_pairs(list(COLUMNS)))
    try:
        axes = fig.get_axes()
        assert len(axes) == 4
        overlay, error = axes[0::2], axes[1::2]
        assert [len(ax.get_lines()) for ax in overlay] == [2, 2]
        assert [len(ax.get_lines()) for ax in error] == [1, 1]
        labels = {ln.get_label() for ln in overlay[1].get_lines()}
        assert labels == {"Plant.q[2]", "Reference.q_ref[2]"}
        np.testing.assert_allclose(error[0].get_lines()[0].get_ydata(), 0.1 * data["time"],
                                   atol=1e-12)
        np.testing.assert_allclose(error[1].get_lines()[0].get_ydata(), -0.2, atol=1e-12)
        assert "max |e| = 0.1" in error[0].get_title()
        assert "max |e| = 0.2" in error[1].get_title()
    finally:
        plt.close(fig)


def test_cosim_plot_overlay_writes_a_png(result, tmp_path, capsys):
    out = tmp_path / "figs" / "overlay.png"
    assert cli(["plot", str(result), "--overlay", "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == PNG
    one = tmp_path / "one.png"
    assert cli(["plot", str(result), "--overlay", "Plant.q[1]", "--out", str(one)]) == 0
    assert one.read_bytes()[:8] == PNG
    assert list(tmp_path.glob("**/.*tmp*")) == []


def test_cosim_plot_overlay_refuses_what_it_cannot_pair(result, tmp_path, capsys):
    assert cli(["plot", str(result), "--overlay", "Plant.theta"]) == 2
    assert "'Plant.theta' has no recorded reference" in capsys.readouterr().err
    assert cli(["plot", str(result), "--overlay", "Plant.nope"]) == 2
    assert "no variable 'Plant.nope'" in capsys.readouterr().err
    t = np.linspace(0.0, 1.0, 11)
    bare = np.zeros(t.size, dtype=[("time", float), ("A.x", float)])
    bare["time"] = t
    path = write_csv(tmp_path / "bare.csv", bare)
    assert cli(["plot", str(path), "--overlay"]) == 2
    assert "--overlay found no output with a recorded reference" in capsys.readouterr().err
    assert not (tmp_path / "bare.png").exists()

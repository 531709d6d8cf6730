"""``cosim paper`` checks its options before the first run and defaults the steady-state start
for short horizons (min(5, t_end / 4))."""

from __future__ import annotations

import pytest

from cosim.cli import main
from cosim.study.experiments import default_ss_start, study_options


def test_default_steady_state_start():
    assert default_ss_start(20.0) == 5.0 and default_ss_start(2.0) == 0.5
    assert study_options(2.0, None) == (2.0, 0.5)
    assert study_options(20.0, None) == (20.0, 5.0)


@pytest.mark.parametrize("t_end, ss, what", [(2.0, 5.0, "--ss-start"), (-1.0, None, "--t-end"),
                                             (0.0015, None, "--t-end"), (2.0, 1.999, "--ss-start")])
def test_bad_options_fail_before_any_run(tmp_path, capsys, t_end, ss, what):
    calls = []
    from cosim.cli import build_parser
    from cosim.study.commands import add_paper_parser

    args = ["paper", "--t-end", str(t_end), "--out", str(tmp_path), "--quiet"]
    if ss is not None:
        args += ["--ss-start", str(ss)]
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    sub.choices.pop("paper")
    add_paper_parser(sub, fmu_handler=lambda a: calls.append(a))
    ns = parser.parse_args(args)
    ns.debug = False
    assert ns.func(ns) == 2
    assert calls == []  # no run started
    err = capsys.readouterr().err
    assert what in err and err.count("\n") == 1


def test_short_horizon_runs_in_process(tmp_path):
    assert main(["paper", "--in-process", "--t-end", "0.5", "--out", str(tmp_path),
                 "--no-figures", "--quiet"]) == 0  # ss_start defaulted to 0.125
    text = (tmp_path / "metrics.json").read_text()
    assert '"status": "ok"' in text

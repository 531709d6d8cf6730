"""The paper's experiment: its qualitative claims on a short horizon, and the output files.

Horizon: 8 s with the steady-state window from 3 s (samples t_k >= 3.0), to keep the suite fast.
The DESIGN.md settings are used unchanged (no retuning). Measured here for this horizon:
rms_e_ss IT2-AFSTC [0.039, 0.0082], FSTC [0.167, 0.118], FSMC [0.199, 0.218],
FSTC-high [0.0995, 0.0356], FSMC-high [0.188, 0.181]; tv_u_per_s_ss FSMC / FSTC = [7.4, 8.0].
(At 6 s / 3 s the chattering ratio of joint 2 is only 1.8 - FSMC's chattering on joint 2 sets in
later - so 6 s is too short for that claim; at 20 s / 5 s it is [34, 5.8].)
"""

from __future__ import annotations

import json

import pytest

from cosim.study.experiments import PAPER_RUNS, check_paper_claims, run_paper_in_process
from cosim.study.metrics import METRIC_KEYS
from cosim.study.plots import FIGURES

T_END = 8.0
SS_START = 3.0


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    return run_paper_in_process(out, t_end=T_END, ss_start=SS_START, figures=False)


def test_paper_runs_definition():
    assert [r.name for r in PAPER_RUNS] == ["IT2-AFSTC", "FSTC", "FSMC", "FSTC-high",
                                            "FSMC-high"]
    for r in PAPER_RUNS:
        assert r.coriolis == "paper" and r.h == 1e-3 and r.t_end == 20.0
        assert r.controller_config().name == r.name
        assert r.arm_params().coriolis == "paper"


def test_all_runs_complete(paper):
    for name, m in paper["metrics"].items():
        assert m["status"] == "ok", (name, m["error"])
        assert m["rows"] == round(T_END / 1e-3)


def _rms(paper, name):
    return paper["metrics"][name]["rms_e_ss"]


def test_it2afstc_tracks_best(paper):
    it2 = _rms(paper, "IT2-AFSTC")
    for other in ("FSTC", "FSMC", "FSTC-high", "FSMC-high"):
        o = _rms(paper, other)
        assert it2[0] < o[0] and it2[1] < o[1], (other, it2, o)


def test_fstc_beats_fsmc(paper):
    a, b = _rms(paper, "FSTC"), _rms(paper, "FSMC")
    assert a[0] < b[0] and a[1] < b[1], (a, b)


@pytest.mark.parametrize("base", ["FSTC", "FSMC"])
def test_high_gains_track_better(paper, base):
    lo, hi = _rms(paper, base), _rms(paper, base + "-high")
    assert hi[0] < lo[0] and hi[1] < lo[1], (hi, lo)


def test_fsmc_chatters_far_more_than_fstc(paper):
    a = paper["metrics"]["FSTC"]["tv_u_per_s_ss"]
    b = paper["metrics"]["FSMC"]["tv_u_per_s_ss"]
    assert b[0] >= 5 * a[0] and b[1] >= 5 * a[1], (a, b)


def test_claims_summary_agrees(paper):
    claims = paper["claims"]
    assert len(claims) == 5 and all(holds for _, holds, _ in claims), claims


def test_metrics_json_and_csv(paper):
    data = json.loads(paper["metrics_json"].read_text())
    assert list(data) == [r.name for r in PAPER_RUNS]
    for m in data.values():
        for k in METRIC_KEYS:
            assert len(m[k]) == 2
        assert m["wall_s"] > 0
    for name, path in paper["csv"].items():
        assert path.name == f"{name}.csv" and path.exists()
    text = paper["report"].read_text()
    assert "| IT2-AFSTC | 1 |" in text and "claims" in text


def test_figures_and_report(tmp_path):
    res = run_paper_in_process(tmp_path, t_end=1.0, ss_start=0.5)
    stems = {p.stem for p, _ in res["figures"]}
    assert stems == {f[0] for f in FIGURES} and len(stems) == 16
    text = res["report"].read_text()
    for p, _ in res["figures"]:
        assert p.exists() and p.stat().st_size > 1000
        assert f"]({p.name})" in text


def test_claims_with_missing_or_failed_runs():
    claims = check_paper_claims({"FSTC": {"status": "failed"}})
    assert not any(holds for _, holds, _ in claims)


def test_paper_subcommand(tmp_path, capsys):
    import argparse

    from cosim.study.commands import add_paper_parser, add_paper_subcommand

    assert add_paper_subcommand is add_paper_parser
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="command")
    add_paper_parser(sub)
    args = parser.parse_args(["paper", "--in-process", "--out", str(tmp_path), "--t-end", "0.5",
                              "--ss-start", "0.25", "--no-figures"])
    assert args.handler is args.func
    assert args.handler(args) == 0
    out = capsys.readouterr().out
    assert "running IT2-AFSTC" in out and "report:" in out
    assert (tmp_path / "metrics.json").exists() and (tmp_path / "report.md").exists()
    # without --in-process the FMU path (here replaced) gets the arguments and its results
    # are reported the same way
    calls = []

    def fake_fmu_path(a):
        calls.append(a.out)
        return run_paper_in_process(a.out, t_end=0.5, ss_start=0.25, figures=False)

    sub2 = argparse.ArgumentParser().add_subparsers(dest="command")
    p = add_paper_parser(sub2, fmu_handler=fake_fmu_path)
    a2 = p.parse_args(["--out", str(tmp_path / "x"), "--quiet"])
    assert a2.handler(a2) == 0 and calls == [str(tmp_path / "x")]

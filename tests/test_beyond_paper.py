"""The in-process study of the presets beyond the paper (cosim.campaign.beyond)."""

import pytest

from cosim.campaign.beyond import compare_to_fstc, evaluate, run_study, widened_draws, write_tables


def row(controller, rms, chat, tv, draw=0, noise=0.0, bounded=True, **kw):
    return dict(study="widened", controller=controller, draw=draw, noise=noise, bounded=bounded,
                rms_e_ss=rms, chattering_ss=chat, tv_u_per_s_ss=tv, **kw)


def test_compare_to_fstc_pairs_draw_and_noise():
    rows = [
        row("FSTC", [0.1, 0.2], [0.02, 0.01], [10.0, 4.0]),
        row("FSTC", [0.1, 0.2], [0.04, 0.02], [20.0, 8.0], noise=1e-3),
        row("A", [0.02, 0.04], [0.02, 0.01], [10.0, 4.0]),              # exactly 5x, equal
        row("A", [0.02, 0.04], [0.03, 0.01], [10.0, 4.0], noise=1e-3),  # vs the noisy FSTC
        row("B", [0.021, 0.01], [0.001, 0.001], [1.0, 1.0]),             # 4.76x on joint 1
        row("C", [0.001, 0.001], [0.001, 0.0011], [1.0, 1.0], draw=1),  # no FSTC on draw 1
        row("D", [0.001, 0.001], [0.001, 0.001], [1.0, 1.0], bounded=False),
    ]
    out = compare_to_fstc(rows)
    a0, a1, b, c, d = out[2:]
    assert a0["track_x"] == pytest.approx(5.0) and a0["better5_smoother"]
    assert a1["chat_ratio"] == pytest.approx(0.75) and a1["better5_smoother"]
    assert b["track_x"] == pytest.approx(0.1 / 0.021) and not b["better5_smoother"]
    assert c["track_x"] is None and not c["better5_smoother"]
    assert not d["better5_smoother"]


def test_widened_draws_follow_the_spec():
    draws = widened_draws("cosim/specs/widened_uncertainty.toml", samples=4)
    assert len(draws) == 4
    for d in draws:
        arm = d["arm"]
        lo1, hi1 = (arm["m1"] - arm["dm1"]) / 2.0, (arm["m1"] + arm["dm1"]) / 2.0
        assert 0.1 <= lo1 <= 1.0 <= hi1 <= 2.0
        assert abs(d["x0"][0]) <= 1.5707963267948966
        assert arm["d_amp"][0] / 0.6 == pytest.approx(arm["d_pos"][0] / 0.2)
    assert widened_draws("cosim/specs/widened_uncertainty.toml", samples=4) == draws


def test_evaluate_and_tables(tmp_path):
    rows = [evaluate(dict(controller=c, t_end=0.4, ss_start=0.2, study="noise", draw=0,
                          noise=1e-3, seed=3)) for c in ("FSTC", "IT2-AFSTC-smooth")]
    assert all(r["status"] == "ok" and r["bounded"] for r in rows)
    again = evaluate(dict(controller="FSTC", t_end=0.4, ss_start=0.2, study="noise", draw=0,
                          noise=1e-3, seed=3))
    assert again["rms_e_ss"] == rows[0]["rms_e_ss"]  # seeded: bit-identical
    rows = compare_to_fstc(rows)
    path = write_tables({"noise": rows}, tmp_path)
    text = path.read_text()
    assert "not the paper's" in text and "IT2-AFSTC-smooth" in text


@pytest.mark.parametrize("kw, msg", [({"workers": 0}, "^workers"), ({"samples": 0}, "^samples"),
                                     ({"t_end": -1.0}, "^t_end")])
def test_run_study_rejects_bad_input(kw, msg):
    with pytest.raises(ValueError, match=msg):
        run_study("noise", **kw)
    with pytest.raises(ValueError, match="^study"):
        run_study("sideways", t_end=1.0)

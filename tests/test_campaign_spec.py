"""Campaign specs: parsing, draws, validation before any run (no cluster here)."""

from __future__ import annotations

import argparse
import functools
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim.campaign.commands import add_sweep_parser
from cosim.campaign.execute import prepare
from cosim.campaign.spec import CampaignError, expand_runs, load_spec, parse_spec

ROOT = Path(__file__).resolve().parents[1]
SPECS = ROOT / "cosim" / "specs"
PAPER = ("IT2AFSTC", "FSTC", "FSMC", "TwoLinkArm", "Reference")


@functools.cache
def _fmus(tmp: str) -> Path:
    out = Path(tmp) / "fmus"
    subprocess.run([sys.executable, str(ROOT / "build_fmus.py"), "--only", *PAPER, "--out",
                    str(out)], check=True, capture_output=True, cwd=ROOT)
    return out


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory) -> Path:
    return _fmus(str(tmp_path_factory.mktemp("campaign_spec")))


def _spec(fmu_dir: Path, **tables) -> dict:
    raw = {"campaign": {"name": "t", "seed": 3, "samples": 3, "stop_time": 0.5},
           "system": {"paper_loop": True, "fmu_dir": str(fmu_dir)},
           "grid": {"controller": ["IT2AFSTC", "FSTC"]},
           "random": {"Arm.q0[1]": {"dist": "uniform", "low": -1.0, "high": 1.0},
                      "k": {"dist": "loguniform", "low": 0.5, "high": 3.0},
                      "Arm.d_freq": {"dist": "normal", "mean": 2.0, "std": 0.1}},
           "derived": {"Arm.d_amp[1]": "0.6 * k"}}
    for k, v in tables.items():
        raw[k] = v
    return raw


def test_runs_are_numbered_grid_major_and_draws_are_paired(fmu_dir):
    spec = parse_spec(_spec(fmu_dir))
    runs = expand_runs(spec)
    assert [r.run_id for r in runs] == list(range(6))
    assert [r.system_key for r in runs] == ["IT2AFSTC"] * 3 + ["FSTC"] * 3
    # paired: draw j is the same at every grid point; the three draws differ
    for j in range(3):
        assert runs[j].inputs["Arm.q0[1]"] == runs[3 + j].inputs["Arm.q0[1]"]
    assert len({r.inputs["Arm.q0[1]"] for r in runs}) == 3
    assert runs[0].params["Arm.d_amp[1]"] == pytest.approx(0.6 * runs[0].inputs["k"])
    assert "k" not in runs[0].params  # auxiliary: a table input, not an FMU parameter
    # each run's values come from SeedSequence(seed).spawn(samples)[j], in declaration order
    rng = np.random.default_rng(np.random.SeedSequence(3).spawn(3)[1])
    q = rng.uniform(-1.0, 1.0)
    k = float(np.exp(rng.uniform(np.log(0.5), np.log(3.0))))
    assert runs[1].inputs["Arm.q0[1]"] == q and runs[1].inputs["k"] == k


def test_unpaired_draws_use_one_child_per_run(fmu_dir):
    raw = _spec(fmu_dir)
    raw["campaign"]["paired"] = False
    runs = expand_runs(parse_spec(raw))
    assert len({r.inputs["Arm.q0[1]"] for r in runs}) == 6
    again = expand_runs(parse_spec(raw))
    assert [r.inputs for r in runs] == [r.inputs for r in again]


@pytest.mark.parametrize("paired", [True, False])
def test_latin_hypercube_draws_put_one_draw_in_each_stratum(fmu_dir, paired):
    """``draw_sampling = "lhs"``: with n draws, each variable has one draw in each of its n
    equal-probability strata (uniform, loguniform and normal alike), the same for a seed
    and, paired, the same at every grid point; independent draws do not stratify."""
    from statistics import NormalDist

    def strata(runs, n):
        cdf = {"Arm.q0[1]": lambda x: (x + 1.0) / 2.0,
               "k": lambda x: np.log(x / 0.5) / np.log(3.0 / 0.5),
               "Arm.d_freq": NormalDist(2.0, 0.1).cdf}
        return {name: sorted(int(f(r.inputs[name]) * n) for r in runs)
                for name, f in cdf.items()}

    raw = _spec(fmu_dir)
    raw["campaign"].update(samples=8, paired=paired, draw_sampling="lhs")
    runs = expand_runs(parse_spec(raw))
    for g in (runs[:8], runs[8:]):
        assert all(v == list(range(8)) for v in strata(g, 8).values())
    assert [r.inputs for r in runs] == [r.inputs for r in expand_runs(parse_spec(raw))]
    same = [a.inputs["k"] == b.inputs["k"] for a, b in zip(runs[:8], runs[8:])]
    assert all(same) if paired else not any(same)
    assert runs[0].params["Arm.d_amp[1]"] == pytest.approx(0.6 * runs[0].inputs["k"])
    raw["campaign"]["draw_sampling"] = "random"
    assert any(v != list(range(8)) for v in strata(expand_runs(parse_spec(raw))[:8], 8).values())
    raw["campaign"]["draw_sampling"] = "sobol"
    with pytest.raises(CampaignError, match="campaign.draw_sampling = 'sobol': expected one of "
                                            "random, lhs"):
        parse_spec(raw)


def test_zip_and_linspace_grid(fmu_dir):
    raw = _spec(fmu_dir, grid={"mode": "zip", "Controller.gamma_a[1]": [1.0, 2.0, 3.0],
                               "Controller.gamma_a[2]": {"linspace": [10.0, 30.0, 3]}},
                random={})
    raw["campaign"]["samples"] = 1
    raw.pop("derived")
    runs = expand_runs(parse_spec(raw))
    assert [(r.params["Controller.gamma_a[1]"], r.params["Controller.gamma_a[2]"])
            for r in runs] == [(1.0, 10.0), (2.0, 20.0), (3.0, 30.0)]
    raw["grid"]["Controller.gamma_a[2]"] = [1.0]
    with pytest.raises(CampaignError, match="differ in length"):
        parse_spec(raw)


def test_spec_hash_ignores_layout_but_not_values(tmp_path, fmu_dir):
    a = tmp_path / "a.toml"
    b = tmp_path / "b.toml"
    a.write_text('[campaign]\nstop_time = 1.0\nseed = 1\n[system]\npaper_loop = true\n')
    b.write_text('[system]\npaper_loop = true\n\n[campaign]\nseed = 1\nstop_time = 1.0  # s\n')
    assert load_spec(a).spec_hash == load_spec(b).spec_hash
    b.write_text('[system]\npaper_loop = true\n[campaign]\nseed = 2\nstop_time = 1.0\n')
    assert load_spec(a).spec_hash != load_spec(b).spec_hash


@pytest.mark.parametrize("tables, needle", [
    ({"fixed": {"Arm.mass": 2.0}}, "Arm.mass"),
    ({"random": {"Controller.gama_a[1]": {"dist": "uniform", "low": 1, "high": 2}}},
     "Controller.gama_a[1]"),
    ({"grid": {"Plant.m1": [1.0]}}, "Plant.m1"),
    ({"fixed": {"Arm.q[1]": 0.3}}, "Arm.q[1]"),  # an output: cannot be set
])
def test_bad_parameter_name_fails_before_any_run(fmu_dir, tables, needle):
    raw = _spec(fmu_dir)
    for k, v in tables.items():
        raw[k] = {**raw.get(k, {}), **v}
    with pytest.raises(CampaignError) as ei:
        prepare(parse_spec(raw))
    assert needle in str(ei.value)


@pytest.mark.parametrize("tables, needle", [
    ({"random": {"Arm.m1": {"dist": "uniform", "low": -2.0, "high": 0.5}}}, "Arm.m1"),
    ({"random": {"Arm.m2": {"dist": "normal", "mean": 0.1, "std": 1.0}}}, "Arm.m2"),
    ({"grid": {"Controller.lambda[1]": [10.0, -5.0]}}, "Controller.lambda[1]"),
    ({"fixed": {"Arm.l1": 0.0}}, "Arm.l1"),
    ({"fixed": {"Arm.dm1": 2.5}}, "Arm.dm1"),     # m1 = 2: the mass would turn negative
    ({"fixed": {"Arm.substep": -1e-4}}, "Arm.substep"),
    ({"fixed": {"Arm.substep": 1e-12}}, "Arm.substep"),        # below the declared 1e-7
    ({"fixed": {"Arm.substep": 2e-8}}, "Arm.substep"),         # < step / 1e5 internal steps
    ({"fixed": {"Arm.integrator": "euler"}}, "Arm.integrator"),
    ({"fixed": {"Controller.lambda[1]": 0.0}}, "Controller.lambda[1]"),
    ({"grid": {"Controller.lambda[2]": [1.0, -0.0]}}, "Controller.lambda[2]"),
    ({"fixed": {"Reference.omega[1]": float("inf")}}, "Reference.omega[1]"),
])
def test_draws_outside_the_physical_range_are_rejected(fmu_dir, tables, needle):
    raw = _spec(fmu_dir)
    raw.setdefault("fixed", {})
    for k, v in tables.items():
        raw[k] = {**raw.get(k, {}), **v}
    with pytest.raises(CampaignError, match="rejected before the campaign starts") as ei:
        prepare(parse_spec(raw))
    assert needle in str(ei.value)


def test_mass_variation_rule_follows_the_switch(fmu_dir):
    raw = _spec(fmu_dir, fixed={"Arm.dm1": 2.5, "Arm.mass_variation": False})
    prepare(parse_spec(raw))  # no variation: the amplitude does not matter


@pytest.mark.parametrize("raw_patch, needle", [
    ({"random": {"x": {"dist": "gamma", "low": 1, "high": 2}}}, "unknown dist"),
    ({"random": {"x": {"dist": "uniform", "low": 2, "high": 1}}}, "low must be < high"),
    ({"derived": {"Arm.m1": "2 * nope"}}, "unknown name 'nope'"),
    ({"derived": {"Arm.m1": "__import__('os')"}}, "unsupported syntax"),
    ({"campaign": {"stop_time": 0.5005, "step": 1e-3}}, "whole number of steps"),
    ({"grid": {"controller": []}}, "empty"),
    ({"bogus": {}}, "unknown table"),
    ({"campaign": {"stop_time": 0.5, "samples": 100_000_000}}, "campaign.samples"),
    ({"campaign": {"stop_time": 0.5, "step": 1e-300}}, "campaign.step"),
    ({"campaign": {"stop_time": float("nan")}}, "campaign.stop_time"),
    ({"campaign": {"stop_time": float("inf")}}, "campaign.stop_time"),
    ({"campaign": {"stop_time": 1e7, "step": 1e-3}}, "exceed the limit"),  # 1e10 steps
    ({"campaign": {"stop_time": 0.5, "algorithm": "euler"}}, "campaign.algorithm"),
    ({"campaign": {"stop_time": 0.5, "timeout_s": 1e9}}, "campaign.timeout_s"),
    ({"grid": {"x": {"linspace": [0, 1, 1e9]}}}, "grid axis 'x'"),
    ({"grid": {"x": {"linspace": [0, 1, 2000]}, "y": {"linspace": [0, 1, 2000]}}},
     "exceed the limit"),
])
def test_spec_errors(fmu_dir, raw_patch, needle):
    raw = _spec(fmu_dir)
    raw.update(raw_patch)
    with pytest.raises(CampaignError, match=needle):
        prepare(parse_spec(raw))


def test_cli_check_and_bad_name_exit_code(tmp_path, fmu_dir, capsys):
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="command")
    add_sweep_parser(sub)
    spec = tmp_path / "bad.toml"
    spec.write_text(f'[campaign]\nstop_time = 0.5\n[system]\nfmu_dir = "{fmu_dir}"\n'
                    '[fixed]\n"Arm.m3" = 1.0\n')
    out = tmp_path / "out"
    args = ap.parse_args(["sweep", str(spec), "--out", str(out), "--workers", "1"])
    assert args.func(args) == 2
    assert "Arm.m3" in capsys.readouterr().err
    assert not out.exists()  # nothing ran, nothing written
    args = ap.parse_args(["sweep", str(SPECS / "quick.toml"), "--out", str(out), "--check",
                          "--fmu-dir", str(fmu_dir)])
    assert args.func(args) == 0
    assert "6 runs" in capsys.readouterr().out


def _campaign_specs() -> list[str]:
    """The shipped campaign specs (a tuning spec, with its [tune] table, is test_tune's; a
    controller TOML, with its [controller] table, test_controller_toml's)."""
    import tomllib

    return sorted(p.name for p in SPECS.glob("*.toml")
                  if not {"tune", "controller"} & set(tomllib.loads(p.read_text())))


@pytest.mark.parametrize("name", _campaign_specs())
def test_shipped_specs_validate(fmu_dir, name):
    spec = load_spec(SPECS / name, fmu_dir=fmu_dir)
    runs, _, _ = prepare(spec)
    assert len(runs) >= 1


def test_default_timeout_bounds_every_run(fmu_dir):
    from cosim.campaign.spec import DEFAULT_TIMEOUT_S

    assert parse_spec(_spec(fmu_dir)).timeout_s == DEFAULT_TIMEOUT_S


def test_missing_controller_never_builds_into_the_fmu_folder(tmp_path, fmu_dir, capsys):
    user = tmp_path / "mine"
    user.mkdir()
    for name in ("TwoLinkArm", "Reference"):
        (user / f"{name}.fmu").write_bytes((fmu_dir / f"{name}.fmu").read_bytes())
    (user / "notes.txt").write_text("keep")
    before = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in user.iterdir()}
    ap = argparse.ArgumentParser()
    add_sweep_parser(ap.add_subparsers(dest="command"))
    for controller in ("NOPE", "FSTC"):  # unknown, and a standard one missing here
        spec = tmp_path / f"{controller}.toml"
        spec.write_text(f'[campaign]\nstop_time = 0.5\n[system]\ncontroller = "{controller}"\n')
        out = tmp_path / f"out-{controller}"
        args = ap.parse_args(["sweep", str(spec), "--out", str(out), "--check",
                              "--fmu-dir", str(user)])
        assert args.func(args) == 2
        assert controller in capsys.readouterr().err
        assert not out.exists()
    after = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in user.iterdir()}
    assert after == before  # --check wrote nothing, the unknown name built nothing
    from cosim.campaign.values import _ensure_fmus

    with pytest.raises(CampaignError, match="NOPE"):  # not even without --check
        _ensure_fmus(user, ["NOPE", "TwoLinkArm"], build=True)
    assert {p.name for p in user.iterdir()} == set(before)

"""``run_tune``: a tuning from its spec to its files (the steps of :mod:`cosim.tune`).

Spec -> the controller FMUs (the one tuned, the baseline) and the system -> the evaluator
(draws, dask) -> the study (new or resumed) -> the search -> the best trial -> its validation on
fresh draws -> ``best.toml``, ``trials.csv``, ``validation.csv``, ``report.md``.
"""

from __future__ import annotations

import hashlib
import math
import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .best import start_config, write_best_toml
from .evaluate import BASELINE, TUNED, Evaluator, controller_fmu
from .report import summarise_validation, write_report, write_trials_csv, write_validation_csv
from .score import draw_measures
from .search import baseline_rows, check_folder, open_study, run_search, trial_records
from .space import resolve_space
from .spec import TuneError, TuneSpec, load_tune_spec

__all__ = ["pick_best", "run_tune"]


def pick_best(records: Sequence[Mapping[str, Any]]) -> Mapping[str, Any] | None:
    """The trial to deliver: among the completed trials meeting the goal on the search draws
    the best tracking; when none does, the lowest objective."""
    done = [r for r in records if r["state"] == "COMPLETE"]
    if not done:
        return None
    met = [r for r in done if r["score"].get("goal_met")]
    if met:
        return min(met, key=lambda r: (r["score"]["t_norm"], r["trial"]))
    return min(done, key=lambda r: (r["value"], r["trial"]))


def _hashes(paths: Mapping[str, Path]) -> dict[str, str]:
    return {k: hashlib.sha256(Path(p).read_bytes()).hexdigest() for k, p in paths.items()}


def _validate(study: Any, ev: Evaluator, best: Mapping[str, Any]) -> dict[str, Any]:
    """The best trial, the starting controller and the baseline on the validation draws
    (recorded in the study: a resume that found nothing new to run reuses them)."""
    spec = ev.spec
    n = len(ev.channels["error"])
    rec = study.user_attrs.get("validation")
    if rec and rec.get("trial") == best["trial"] and len(rec.get("best", [])) == \
            len(ev.validation):
        rows = rec
    else:
        jobs = [(TUNED, d, dict(best["params"])) for d in ev.validation]
        jobs += [(TUNED, d, {}) for d in ev.validation]
        got = ev.run(jobs)
        m = len(ev.validation)
        from .search import _compact

        rows = {"trial": best["trial"], "best": [_compact(r, n) for r in got[:m]],
                "start": [_compact(r, n) for r in got[m:]]}
        study.set_user_attr("validation", rows)
    base = baseline_rows(study, ev, ev.validation, "baseline_validation")
    measures = {name: [draw_measures(r, b, spec.goal, n) for r, b in zip(rows[key], base)]
                for name, key in ((f"tuned (trial {best['trial']})", "best"),
                                  (f"start ({_label(spec.controller)})", "start"))}
    if spec.goal.relative:
        measures[f"baseline ({_label(spec.goal.baseline)})"] = [
            draw_measures(b, b, spec.goal, n) for b in base]
    from .evaluate import validation_seed

    return {"draws": len(ev.validation), "seed": validation_seed(spec.seed),
            "noise_seeds": [d.noise_seed for d in ev.validation], "measures": measures,
            "summary": summarise_validation(measures)}


def _label(name: str | None) -> str:
    return Path(name).name if name and ("/" in name or os.sep in name) else str(name)


def _from_spec(path: str | os.PathLike, spec_file: Path) -> str:
    """``path`` as the spec names it: relative to the spec's folder (absolute where it cannot
    be, e.g. on another drive)."""
    try:
        return os.path.relpath(path, Path(spec_file).parent)
    except ValueError:
        return str(path)


def run_tune(spec: TuneSpec | str | os.PathLike, out: str | os.PathLike,
             workers: int | None = None, scheduler: str | None = None, resume: bool = False,
             trials: int | None = None, quiet: bool = False, client: Any = None
             ) -> dict[str, Any]:
    """Run (or resume) a tuning and write its files into ``out``; returns its summary.

    Parameters
    ----------
    spec : TuneSpec or path-like
        The spec or its TOML file.
    out : path-like
        Output folder (``study.journal`` there holds the tuning's state).
    workers, scheduler : optional
        A local cluster of ``workers`` processes, or an existing scheduler's address.
    resume : bool
        Continue the tuning in ``out`` (same spec; ``trials`` may grow).
    trials : int, optional
        Trial budget overriding ``[tune] trials``.
    quiet : bool
        No progress bar or summary line.
    client : distributed.Client, optional
        An existing client (workers/scheduler ignored).
    """
    import optuna

    if not isinstance(spec, TuneSpec):
        spec = load_tune_spec(spec)
    budget = int(trials) if trials is not None else spec.trials
    if budget < 1:
        raise TuneError(f"--trials = {budget}: must be >= 1")
    outp = Path(out)
    outp.mkdir(parents=True, exist_ok=True)
    check_folder(outp, resume)  # before any build
    fmus = {TUNED: controller_fmu(spec.controller, spec, outp)}
    if spec.goal.relative:
        fmus[BASELINE] = controller_fmu(spec.goal.baseline, spec, outp)
    ev = Evaluator(spec, outp, fmus)
    model = str(getattr(ev.controller_md, "modelName", "") or "")
    config, fmu_table = start_config(spec.controller, model)
    dims = resolve_space(spec.space, ev.controller_md, Path(fmus[TUNED]).name)
    try:
        ev.start(workers, scheduler, client)
        batch = spec.batch or max(1, math.ceil(ev.n_workers() / spec.draws))
        study = open_study(outp, spec, dims, batch, resume, _hashes(
            {**fmus, **{f"system:{c}": p for c, p in _system_fmus(ev).items()}}))
        n = len(ev.channels["error"])
        names = [d.name for d in dims]

        def checkpoint() -> None:
            write_trials_csv(outp / "trials.csv", trial_records(study), names, n)

        timing = run_search(study, ev, dims, budget, batch, quiet, checkpoint)
        records = trial_records(study)
        write_trials_csv(outp / "trials.csv", records, names, n)
        best = pick_best(records)
        validation = _validate(study, ev, best) if best is not None else None
    finally:
        ev.close()
    if best is not None:
        write_best_toml(outp / "best.toml", config, fmu_table, best["params"],
                        f"{config.get('name', 'controller')}-tuned",
                        header=f"Tuned by cosim tune (trial {best['trial']}) from "
                               f"{_label(spec.controller)}; spec {spec.source}")
        write_validation_csv(outp / "validation.csv", validation, ev.validation, n)
    info = {"name": spec.source.stem, "spec": str(spec.source), "spec_hash": spec.spec_hash,
            "system": "paper" if spec.paper else _from_spec(spec.system, spec.source),
            "controller": _label(spec.controller), "baseline": _label(spec.goal.baseline),
            "sampler": spec.sampler,
            "optuna": optuna.__version__, "draws": spec.draws, "stop_time": spec.stop_time,
            "step": spec.step, "trials": budget, "batch": batch,
            "goal": {k: getattr(spec.goal, k) for k in ("baseline", "tracking_ratio",
                                                        "chattering_ratio", "tv_ratio",
                                                        "quantile",
                                                        "rms_e_ss", "chattering",
                                                        "tv_per_s")},
            "dims": [vars(d) for d in dims], "best_trial": best["trial"] if best else None,
            "best_params": dict(best["params"]) if best else None, "timing": timing,
            "channels": ev.channels,
            "e_unit": ", ".join(dict.fromkeys(ev.channels.get("error_units", [])))}
    write_report(outp, info, records, validation)
    if not quiet:
        print(f"cosim tune: {sum(r['state'] == 'COMPLETE' for r in records)} trials; best "
              f"trial {info['best_trial']} -> {outp / 'best.toml'}; report "
              f"{outp / 'report.md'}", file=sys.stderr)
    return info


def _system_fmus(ev: Evaluator) -> dict[str, Path]:
    from ..engine.ssp import read_system

    return dict(read_system(ev.ssp).components)

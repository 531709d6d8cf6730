"""The optimiser and the tuning loop: optuna over the controller's parameters, resumable.

The study lives in ``DIR/study.journal`` (optuna's journal storage: an append-only file,
about 4 ms per trial where its SQLite storage costs 31, which the client's share of the cores
paid for): every finished trial, its parameters, its per-draw metrics (user attributes), the
baseline's runs and the validation are in it, so an interrupted tuning loses nothing but the
runs of the batches in flight: ``--resume`` marks their trials failed and asks for their
parameters again. A folder from before (``DIR/study.db``, SQLite) resumes in its own storage.
Trials go in batches (``[tune] batch``, default enough trials to keep the workers busy), every
trial's draws as one set of tasks on the dask cluster, two batches in flight; TPE runs with
the constant liar so the trials in flight differ, CMA-ES starts from the controller's own
values. The first trial is
the starting controller itself (its values clipped into the ranges).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from ..campaign.execute import progress_bar
from .evaluate import BASELINE, TUNED, Draw, Evaluator
from .score import DRAW_KEYS, draw_measures, score_trial
from .space import Dimension
from .spec import TuneError, TuneSpec

__all__ = ["STUDY_FILES", "STUDY_NAME", "check_folder", "make_sampler", "open_study",
           "run_search", "study_file", "trial_records"]

STUDY_NAME = "cosim-tune"
#: The study's file in the output folder: the journal, or the SQLite file of earlier tunings.
STUDY_FILES = ("study.journal", "study.db")


def study_file(out: Path) -> Path | None:
    """The study's file in ``out`` (a journal or an earlier tuning's SQLite), None if none."""
    return next((out / f for f in STUDY_FILES if (out / f).is_file()), None)


def check_folder(out: Path, resume: bool) -> Path | None:
    """The study's file in ``out`` after checking it fits ``resume``: a second tuning in the
    same folder without ``--resume`` is refused, and so is a resume with nothing there."""
    found = study_file(out)
    if found is not None and not resume:
        raise TuneError(f"{out} already holds a tuning ({found.name}): use --resume to "
                        "continue it or choose another --out")
    if resume and found is None:
        raise TuneError(f"{out}: nothing to resume (no {' or '.join(STUDY_FILES)})")
    return found


def _storage(path: Path) -> Any:
    import optuna

    if path.suffix == ".db":
        return optuna.storages.RDBStorage(f"sqlite:///{path.resolve()}",
                                          engine_kwargs={"connect_args": {"timeout": 60}})
    from optuna.storages.journal import JournalFileBackend

    return optuna.storages.JournalStorage(JournalFileBackend(str(path)))


def make_sampler(spec: TuneSpec, dims: Sequence[Dimension], batch: int) -> Any:
    """optuna's sampler for ``[tune] sampler`` (seeded by ``[tune] seed``)."""
    import optuna

    if spec.sampler == "cmaes":
        x0 = {d.name: min(max(d.start, d.lo), d.hi) for d in dims}
        return optuna.samplers.CmaEsSampler(x0=x0, seed=spec.seed, n_startup_trials=1,
                                            warn_independent_sampling=False)
    if spec.sampler == "random":
        return optuna.samplers.RandomSampler(seed=spec.seed)
    return optuna.samplers.TPESampler(seed=spec.seed, multivariate=True,
                                      constant_liar=True,  # trials in flight (run_search)
                                      n_startup_trials=min(10, max(2, spec.trials // 5)))


def open_study(out: Path, spec: TuneSpec, dims: Sequence[Dimension], batch: int,
               resume: bool, fmu_hashes: Mapping[str, Any]) -> Any:
    """The study in ``out`` (:func:`study_file`): new (refused when one exists without
    ``resume``) or resumed (refused when the spec or the FMUs changed); stale running trials
    recovered."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    found = check_folder(out, resume)
    exists = found is not None
    storage = _storage(found or out / STUDY_FILES[0])
    study = optuna.create_study(study_name=STUDY_NAME, storage=storage, direction="minimize",
                                sampler=make_sampler(spec, dims, batch), load_if_exists=True)
    attrs = study.user_attrs
    if exists:
        if attrs.get("spec_hash") != spec.spec_hash:
            raise TuneError(f"cannot resume: the spec changed (hash "
                            f"{str(attrs.get('spec_hash', '?'))[:12]} recorded, "
                            f"{spec.spec_hash[:12]} now; only trials and validation_draws "
                            "may change); use another --out")
        if attrs.get("fmu_hashes") != dict(fmu_hashes):
            raise TuneError("cannot resume: the controller or system FMUs changed since the "
                            "tuning started; use another --out")
        _recover(study)
    else:
        study.set_user_attr("spec_hash", spec.spec_hash)
        study.set_user_attr("fmu_hashes", dict(fmu_hashes))
        study.enqueue_trial({d.name: min(max(d.start, d.lo), d.hi) for d in dims},
                            user_attrs={"start": True})
    return study


def _recover(study: Any) -> None:
    """Trials left running by an interruption: marked failed, their parameters asked again."""
    import optuna

    for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        study.tell(t.number, state=optuna.trial.TrialState.FAIL)
        study.enqueue_trial(dict(t.params), user_attrs={"requeued_from": t.number,
                                                        **({"start": True} if
                                                           t.user_attrs.get("start") else {})})


def _distributions(dims: Sequence[Dimension]) -> dict[str, Any]:
    from optuna.distributions import FloatDistribution

    return {d.name: FloatDistribution(d.lo, d.hi, log=d.log) for d in dims}


def _compact(row: Mapping[str, Any], n: int) -> dict[str, Any]:
    """What a run's row keeps in the study: status and the per-channel metrics."""
    out: dict[str, Any] = {"status": row.get("status"), "error": row.get("error", "")}
    for k in DRAW_KEYS:
        for i in range(1, n + 1):
            out[f"{k}[{i}]"] = row.get(f"{k}[{i}]")
    return out


def baseline_rows(study: Any, ev: Evaluator, draws: Sequence[Draw], attr: str
                  ) -> list[dict[str, Any]]:
    """The baseline's runs on ``draws`` (from the study when recorded, else run and
    recorded under ``attr``)."""
    if not ev.spec.goal.relative:
        return [{} for _ in draws]
    n = len(ev.channels["error"])
    have = study.user_attrs.get(attr)
    if have is not None and len(have) == len(draws):
        return list(have)
    rows = [_compact(r, n) for r in ev.run([(BASELINE, d, {}) for d in draws])]
    study.set_user_attr(attr, rows)
    return rows


def _complete(study: Any) -> int:
    import optuna

    return len(study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)))


#: Seconds between two checkpoints (``trials.csv``) during the search.
CHECKPOINT_S = 5.0


def run_search(study: Any, ev: Evaluator, dims: Sequence[Dimension], trials: int,
               batch: int, quiet: bool = False,
               on_batch: Callable[[], None] | None = None) -> dict[str, Any]:
    """Ask, evaluate and tell trials in batches until ``trials`` are complete; returns the
    timing of this call (trials run, seconds, trials per minute).

    Two batches are in flight: the next batch is asked and submitted before the runs of the
    current one are read and told, so the workers run while this process records (optuna's
    storage costs tens of ms per trial). The order of asks and tells does not depend on
    timing, so a seed gives the same trials. ``on_batch`` (the ``trials.csv`` checkpoint) is
    called at most every :data:`CHECKPOINT_S` seconds and after the last batch."""
    spec = ev.spec
    n = len(ev.channels["error"])
    base = baseline_rows(study, ev, ev.search, "baseline_search")
    dist = _distributions(dims)
    done = _complete(study)
    bar = progress_bar(trials, done, quiet, unit="trial", desc="tune")
    t0 = time.perf_counter()
    last_checkpoint = t0
    ran = 0
    flight: list[tuple[list[Any], Any]] = []
    asked = done

    def submit() -> None:
        nonlocal asked
        k = min(batch, trials - asked)
        if k <= 0:
            return
        group = [study.ask(dist) for _ in range(k)]
        asked += k
        jobs = []
        for t in group:
            values = {d.name: float(t.params[d.name]) for d in dims}
            ev.check_values(values)
            jobs += [(TUNED, d, values) for d in ev.search]
        flight.append((group, ev.submit(jobs)))

    try:
        submit()
        while flight:
            submit()  # the next batch runs while this one is recorded
            group, pending = flight.pop(0)
            rows = ev.collect(pending)
            for j, t in enumerate(group):
                mine = rows[j * len(ev.search):(j + 1) * len(ev.search)]
                meas = [draw_measures(r, b, spec.goal, n) for r, b in zip(mine, base)]
                sc = score_trial(meas, spec.goal)
                t.set_user_attr("draws", [_compact(r, n) for r in mine])
                t.set_user_attr("score", _json_safe(sc))
                study.tell(t, sc["objective"])
            done += len(group)
            ran += len(group)
            if bar is not None:
                bar.update(len(group))
            now = time.perf_counter()
            if on_batch is not None and (now - last_checkpoint >= CHECKPOINT_S or not flight):
                on_batch()
                last_checkpoint = now
    finally:
        for _, pending in flight:  # interrupted: these trials stay RUNNING (resume requeues)
            pending.release()
        if bar is not None:
            bar.close()
    dt = time.perf_counter() - t0
    return {"trials_run": ran, "search_s": dt,
            "trials_per_min": ran / dt * 60.0 if ran and dt > 0 else None,
            "workers": ev.n_workers()}


def _json_safe(d: Mapping[str, Any]) -> dict[str, Any]:
    out = {}
    for k, v in d.items():
        if isinstance(v, float) and not math.isfinite(v):
            v = "inf" if v > 0 else ("-inf" if v < 0 else "nan")
        out[k] = v
    return out


def trial_records(study: Any) -> list[dict[str, Any]]:
    """Every trial of the study as plain data: number, state, parameters, score, draws."""
    out = []
    for t in study.get_trials(deepcopy=False):
        sc = {k: (float(v) if isinstance(v, str) and v in ("inf", "-inf", "nan") else v)
              for k, v in (t.user_attrs.get("score") or {}).items()}
        out.append({"trial": t.number, "state": t.state.name, "params": dict(t.params),
                    "value": t.value, "score": sc, "draws": t.user_attrs.get("draws") or [],
                    "start": bool(t.user_attrs.get("start"))})
    return out

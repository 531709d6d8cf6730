"""Running a campaign on dask: the worker plugin, the task, the client.

Worker side: :class:`CampaignPlugin` carries the FMUs as bytes and the system templates to
each worker; :func:`execute_run` (the task) runs one co-simulation in the worker's child
process (:mod:`cosim.campaign.child`) and turns a crash or a timeout into a ``failed`` row.
Client side: :func:`prepare` and :func:`run_campaign` (validation before the first run,
resume, streaming the rows into the table, the summary and the report).
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .child import THREAD_ENV, Child, ChildDied, signal_name
from .spec import STATUSES, CampaignError, CampaignSpec, RunSpec, canonical, expand_runs, load_spec
from .table import (
    flatten_row,
    format_cell,
    read_table,
    table_columns,
    write_binary_table,
    write_csv,
)
from .values import (
    SYSTEM_PARAMS,
    SystemTemplate,
    channel_info,
    resolve_system,
    validate_names,
    validate_runs,
)

__all__ = ["CampaignPlugin", "execute_run", "make_client", "prepare", "run_campaign",
           "run_settings", "system_keys"]


_WORKER_STATE: dict[str, dict[str, Any]] = {}
_CHILD: dict[str, Any] = {}
_CHILD_LOCK = threading.Lock()


try:  # dask is optional (the ``campaign`` extra): the plugin must be a real WorkerPlugin
    from distributed import WorkerPlugin as _PluginBase
except ImportError:  # pragma: no cover
    _PluginBase = object


class CampaignPlugin(_PluginBase):
    """dask worker plugin carrying the campaign's FMUs as bytes and its system templates.

    ``setup`` writes each FMU once into the worker's local directory (keyed by its SHA-256)
    and registers the systems under the campaign key; tasks then find them by that key."""

    idempotent = False

    def __init__(self, key: str, files: Mapping[str, bytes],
                 systems: Mapping[str, SystemTemplate],
                 settings: Mapping[str, Any] | None = None):
        self.key = key
        self.files = dict(files)
        self.systems = dict(systems)
        self.settings = dict(settings or {})
        self.name = f"cosim-campaign-{key[:16]}"

    def setup(self, worker: Any = None) -> None:
        """Write the FMUs to ``<local dir>/cosim-fmus/<sha256>.fmu`` (once per worker)."""
        base = Path(getattr(worker, "local_directory", None) or tempfile.gettempdir())
        d = base / "cosim-fmus"
        d.mkdir(parents=True, exist_ok=True)
        paths = {}
        for h, data in self.files.items():
            p = d / f"{h}.fmu"
            if not (p.is_file() and p.stat().st_size == len(data)):
                tmp = d / f".{h}.{os.getpid()}.tmp"
                tmp.write_bytes(data)
                os.replace(tmp, p)
            paths[h] = str(p)
        _WORKER_STATE[self.key] = {"paths": paths, "systems": self.systems, "dir": str(d)}
        if self.settings:  # start the child now and load every system once (one-time cost)
            msg = {"cmd": "warm", "settings": self.settings,
                   "systems": [_system_msg(self.key, k) for k in self.systems]}
            try:
                with _CHILD_LOCK:
                    _child_for(str(d)).call(msg, 300.0)
            except ChildDied:
                _CHILD.pop("child", None)

    def teardown(self, worker: Any = None) -> None:
        """Stop this worker's co-simulation child."""
        _stop_child()


def _stop_child() -> None:
    with _CHILD_LOCK:
        c = _CHILD.pop("child", None)
    if c is not None:
        c.close()


def _system_msg(campaign_key: str, system_key: str) -> dict[str, Any]:
    state = _WORKER_STATE[campaign_key]
    tpl = state["systems"][system_key]
    return {"system_key": f"{campaign_key}:{system_key}",
            "components": {c: state["paths"][h] for c, h in tpl.components.items()},
            "connections": tpl.connections, "parameters": tpl.parameters,
            "start_time": tpl.start_time, "name": tpl.name}


def _child_for(workdir: str) -> Child:
    """This worker's child process (started when missing or dead); hold ``_CHILD_LOCK``."""
    child = _CHILD.get("child")
    if child is None or child.proc.poll() is not None:
        if child is not None:
            child.close()
        child = Child(workdir)
        _CHILD["child"] = child
    return child


def _retire(child: Child) -> None:
    """Stop a child whose FMUs may be unusable (killed: a fatal FMU must not be freed)."""
    try:
        child.kill()
        child.close()
    except Exception:  # pragma: no cover - best effort
        pass


def execute_run(campaign_key: str, system_key: str, run_id: int, params: dict[str, Any],
                settings: dict[str, Any]) -> dict[str, Any]:
    """The dask task: run one co-simulation in this worker's child process; one row of
    scalars (status, metrics, times) back.  Never raises for a failing run."""
    t0 = time.perf_counter()
    started = time.time()
    state = _WORKER_STATE.get(campaign_key)
    if state is None:
        raise RuntimeError(f"campaign {campaign_key[:12]} is not set up on this worker "
                           "(worker plugin missing)")
    msg = {"cmd": "run", **_system_msg(campaign_key, system_key), "params": params,
           "settings": settings}
    with _CHILD_LOCK:
        child = _child_for(state["dir"])
        start: dict[str, Any] = {}
        try:
            child.progress.reset()
            row = _request(child, {**msg, "progress": str(child.progress.path)},
                           settings.get("timeout_s"), start)
        except ChildDied as e:
            _CHILD.pop("child", None)
            where = child.progress.read()
            try:
                child.close()
            except Exception:
                pass
            row = _died_row(e, where, start, settings)
        else:
            if row.get("status") == "failed":
                # a failed run may leave an FMU that returned fmi2Fatal (never to be called
                # again in that process) or a damaged one: the next run gets a fresh child
                _CHILD.pop("child", None)
                _retire(child)
    row["wall_s"] = time.perf_counter() - t0
    row["span"] = (started, time.time())
    row["run_id"] = run_id
    try:
        import socket

        row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    except Exception:  # pragma: no cover
        row["worker"] = str(os.getpid())
    return row


def _request(child: Child, msg: dict[str, Any], timeout: float | None,
             start: dict[str, Any]) -> dict[str, Any]:
    """Send one run to the child and return its row; its ``start`` message (the master's
    order, start time and step) is kept in ``start``."""
    try:
        child.err.truncate(0)
    except OSError:
        pass
    deadline = None if timeout is None else time.monotonic() + timeout
    child.send(msg)
    while True:
        reply = child.recv(deadline)
        if reply.get("type") != "start":
            return reply
        start.update(reply)


def _died_row(e: ChildDied, where: tuple[int, int], start: Mapping[str, Any],
              settings: Mapping[str, Any]) -> dict[str, Any]:
    """The row of a run whose child crashed or was killed at its timeout: the time and the
    steps completed and the component that was running (from the progress page)."""
    k, unit = where
    order = list(start.get("order", ()))
    comp = order[unit - 1] if 0 < unit <= len(order) else None
    t = float(start["t0"]) + k * float(start["step"]) if start else math.nan
    at = (f" in component {comp} in the step from t={t:.9g}" if comp else "") + \
        (f" ({k} steps completed)" if start else "")
    if e.timeout:
        err = f"timeout: the run exceeded {settings.get('timeout_s')} s and was killed{at}"
    else:
        err = f"FMU crashed the co-simulation process ({signal_name(e.code)}){at}"
    return {"status": "failed", "error": err, "log": e.tail, "t_end": t,
            "steps": k if start else 0, "sim_s": math.nan, "metrics": None}


def progress_bar(total: int, initial: int, quiet: bool, unit: str = "run",
                 desc: str = "sweep") -> Any:
    """A tqdm bar on stderr (shown on a terminal only), or None when ``quiet`` or without
    tqdm; shared by ``cosim sweep`` (runs) and ``cosim tune`` (trials)."""
    if quiet:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        return None
    return tqdm(total=total, initial=initial, unit=unit, desc=desc, file=sys.stderr,
                disable=not sys.stderr.isatty())


def run_settings(spec: CampaignSpec) -> dict[str, Any]:
    """What every run of the campaign shares (the task's ``settings``): horizon, step,
    algorithm, the metrics' variables and the status thresholds, the timeout."""
    return {"stop_time": spec.stop_time, "step": spec.step, "algorithm": spec.algorithm,
            "ss_start": spec.ss_start, "error": spec.error_vars, "control": spec.control_vars,
            "state": spec.state_vars, "sampled": spec.sampled, "bound": spec.bound,
            "diverge": spec.diverge, "timeout_s": spec.timeout_s}


def prepare(spec: CampaignSpec, build: bool = True):
    """Expand and validate the runs and resolve the FMUs: everything a campaign checks
    before the first run. Returns ``(runs, systems, files)``."""
    systems, files, mds = resolve_system(spec, system_keys(spec), build)
    for k, tpl in systems.items():
        SYSTEM_PARAMS[k] = dict(tpl.parameters)
    validate_names(spec, mds)
    runs = expand_runs(spec)
    validate_runs(spec, runs, mds)
    spec.channels = channel_info(spec, mds)
    return runs, systems, files


def system_keys(spec: CampaignSpec) -> list[str]:
    """The campaign's system keys: the controllers of the axis (paper loop: FMU names; SSP:
    names of the controllers swapped in), or ``"ssp"`` for an SSP system as it is."""
    if spec.paper_loop:
        return [str(c) for c in spec.grid.get("controller", [spec.controller])]
    if "controller" in spec.grid:
        return [str(c) for c in spec.grid["controller"]]
    return [spec.controller] if spec.controller is not None else ["ssp"]


def run_campaign(
    spec: CampaignSpec | str | os.PathLike,
    out: str | os.PathLike,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    quiet: bool = False,
    report: bool = True,
    client: Any = None,
    max_runs: int | None = None,
    on_row: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Run a campaign and write its results (see the module docstring).

    Parameters
    ----------
    spec : CampaignSpec or path-like
        The spec (or its TOML file).
    out : path-like
        Output folder.
    workers : int, optional
        Worker processes of the local cluster (default: the core count).
    scheduler : str, optional
        Address of an existing dask scheduler (``tcp://host:8786``): used instead of a
        local cluster.
    resume : bool
        Continue an interrupted campaign in ``out`` (refuses when the spec hash changed).
    quiet : bool
        No progress bar or summary line.
    report : bool
        Write ``report.md`` and figures at the end.
    client : distributed.Client, optional
        An existing client (tests, benchmarks); ``workers``/``scheduler`` are then ignored.
    max_runs : int, optional
        Stop submitting after this many new runs (an interrupted campaign, for tests).
    on_row : callable, optional
        Called with each flattened row as it arrives.

    Returns
    -------
    dict
        Summary: counts per status, elapsed time, throughput, paths.
    """
    if not isinstance(spec, CampaignSpec):
        spec = load_spec(spec)
    outp = Path(out)
    runs, systems, files = prepare(spec)
    outp.mkdir(parents=True, exist_ok=True)
    with _campaign_lock(outp):
        return _run_locked(spec, outp, runs, systems, files, workers, scheduler, resume,
                           quiet, report, client, max_runs, on_row)


def _run_locked(spec: CampaignSpec, outp: Path, runs: list[RunSpec],
                systems: Mapping[str, SystemTemplate], files: Mapping[str, bytes],
                workers: int | None, scheduler: str | None, resume: bool, quiet: bool,
                report: bool, client: Any, max_runs: int | None,
                on_row: Callable[[dict[str, Any]], None] | None) -> dict[str, Any]:
    """:func:`run_campaign` once the folder's lock is held."""
    cols = table_columns(spec, len(spec.error_vars))
    csv_path = outp / "results.csv"
    meta_path = outp / "campaign.json"
    fmu_hashes = {k: dict(t.components) for k, t in systems.items()}
    done: dict[int, dict[str, Any]] = {}
    old: dict[str, Any] = {}
    if meta_path.exists() or csv_path.exists():
        if not resume:
            raise CampaignError(f"{outp} already holds a campaign: use --resume to continue "
                                "it or choose another --out")
        try:
            old = json.loads(meta_path.read_text())
        except (OSError, ValueError):
            raise CampaignError(f"{meta_path} is missing or unreadable: cannot resume") \
                from None
        if old.get("spec_hash") != spec.spec_hash:
            raise CampaignError(f"cannot resume: the spec's hash changed "
                                f"({old.get('spec_hash', '?')[:12]} recorded, "
                                f"{spec.spec_hash[:12]} now); use another --out")
        if old.get("fmu_hashes") != fmu_hashes:
            changed = sorted(k for k in set(fmu_hashes) | set(old.get("fmu_hashes") or {})
                             if (old.get("fmu_hashes") or {}).get(k) != fmu_hashes.get(k))
            raise CampaignError(f"cannot resume: the FMUs differ from those of the first part "
                                f"of the campaign (system(s) {', '.join(changed)}); rows of "
                                "two FMU versions would mix: use another --out")
        if csv_path.exists():
            for r in read_table(csv_path):
                if isinstance(r.get("run_id"), int) and not _poisoned(r):
                    done[r["run_id"]] = r
    outp.mkdir(parents=True, exist_ok=True)
    meta: dict[str, Any] = {"name": spec.name, "spec_hash": spec.spec_hash,
                            "spec_file": str(spec.source) if spec.source else None,
                            "spec": spec.raw, "runs": len(runs), "columns": cols,
                            "fmu_hashes": fmu_hashes, "paper_loop": spec.paper_loop,
                            "varied": spec.varied,
                            "swept": list(dict.fromkeys([*spec.grid,
                                                         *[r.name for r in spec.random]])),
                            "grid": list(spec.grid), "stop_time": spec.stop_time,
                            "ss_start": spec.ss_start, "step": spec.step,
                            "bound": spec.bound, "diverge": spec.diverge,
                            "channels": spec.channels,
                            "controller_column": "controller" in cols}
    _write_json(meta_path, meta)
    if not csv_path.exists() or not done:
        write_csv(csv_path, cols, [])
    else:  # rewrite what was read (drops a partial last line) before appending
        write_csv(csv_path, cols, [done[k] for k in sorted(done)])
    todo = [r for r in runs if r.run_id not in done]
    if max_runs is not None:
        todo = todo[:max_runs]
    (outp / "logs").mkdir(exist_ok=True)

    t_start = time.perf_counter()
    timing: dict[str, Any] = {}
    own_cluster = None
    own_client = None
    new_rows: list[dict[str, Any]] = []
    try:
        if todo:
            if client is None:
                own_client, own_cluster = make_client(workers, scheduler)
                client = own_client
            new_rows = _execute(client, spec, todo, systems, files, cols, csv_path, outp,
                                len(done), len(runs), quiet, on_row, timing)
    finally:
        if own_client is not None:
            own_client.close()
        if own_cluster is not None:
            own_cluster.close()
    elapsed = time.perf_counter() - t_start
    for r in new_rows:
        done[r["run_id"]] = r
    rows = [done[k] for k in sorted(done)]
    write_csv(csv_path, cols, rows)
    counts = {s: sum(1 for r in rows if r.get("status") == s) for s in STATUSES}
    sims = [r["sim_s"] for r in new_rows if isinstance(r.get("sim_s"), float)
            and math.isfinite(r["sim_s"])]
    run_s = timing["t_last"] - timing["t_submit"] if "t_last" in timing else 0.0
    meta.update(counts=counts, complete=len(rows) == len(runs), elapsed_s=elapsed,
                new_runs=len(new_rows), setup_s=timing.get("setup_s"), run_phase_s=run_s,
                runs_per_min=(len(new_rows) / run_s * 60.0) if new_rows and run_s else None,
                sim_s_total=float(sum(sims)),
                workers=timing.get("workers"))
    spans = timing.get("spans", [])
    if spans:  # per worker: busy time (tasks) / (first start .. last end)
        per: dict[str, list[tuple[float, float]]] = {}
        for w, a, b in spans:
            per.setdefault(w, []).append((a, b))
        meta["worker_busy_s"] = {w: float(sum(b - a for a, b in v)) for w, v in per.items()}
        meta["worker_span_s"] = {w: float(max(b for _, b in v) - min(a for a, _ in v))
                                 for w, v in per.items()}
        gaps = [b2[0] - b1[1] for v in per.values() for b1, b2 in
                zip(sorted(v), sorted(v)[1:])]
        meta["mean_gap_between_runs_s"] = float(np.mean(gaps)) if gaps else None
        meta["first_start_delay_s"] = float(min(a for _, a, _ in spans)
                                            - timing["t_submit_epoch"])
        meta["last_result_delay_s"] = float(timing["t_last_epoch"]
                                            - max(b for _, _, b in spans))
    if not new_rows and old.get("new_runs"):  # nothing left to run: keep the last timing
        for k in ("elapsed_s", "new_runs", "setup_s", "run_phase_s", "runs_per_min",
                  "sim_s_total", "workers"):
            meta[k] = old.get(k)
    table_path = write_binary_table(outp, cols, rows, {k: meta[k] for k in
                                                        ("name", "spec_hash", "runs")})
    meta["table"] = table_path.name
    _write_json(meta_path, meta)
    if report and rows:
        from .report import write_report

        meta["report"] = str(write_report(outp))
    if not quiet:
        print(f"cosim sweep: {len(rows)}/{len(runs)} runs "
              f"({', '.join(f'{v} {k}' for k, v in counts.items())}) in {elapsed:.1f} s "
              f"-> {csv_path}", file=sys.stderr)
    return meta


#: Errors of rows that another run's fmi2Fatal poisoned (before fresh children per failure):
#: such rows say nothing about their own run and are run again on --resume.
_POISON = "cannot be used again in this process"


def _poisoned(row: Mapping[str, Any]) -> bool:
    return row.get("status") == "failed" and _POISON in str(row.get("error", ""))


def _write_json(path: Path, obj: Any) -> None:
    """Write ``path`` atomically (a temporary file in the same folder, then a rename)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(obj, indent=2, default=str) + "\n")
    os.replace(tmp, path)


class _campaign_lock:
    """An exclusive ``fcntl`` lock on ``<out>/.campaign.lock`` for the campaign's lifetime:
    a second campaign (or ``--resume``) in the same folder is refused while one runs. The
    lock dies with its process (kill -9 included), so a stale lock file never blocks."""

    def __init__(self, outp: Path):
        self.path = outp / ".campaign.lock"
        self.fd: int | None = None

    def __enter__(self) -> _campaign_lock:
        import fcntl

        self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(self.fd)
            self.fd = None
            raise CampaignError(f"{self.path.parent} is in use by another campaign (lock "
                                f"{self.path.name} held); wait for it or choose another "
                                "--out") from None
        os.ftruncate(self.fd, 0)
        os.write(self.fd, f"{os.getpid()}\n".encode())
        return self

    def __exit__(self, *exc: Any) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


def _n_workers(client: Any) -> int | None:
    try:
        return len(client.scheduler_info()["workers"])
    except Exception:
        return None


def make_client(workers: int | None, scheduler: str | None):
    """A dask client on ``scheduler``, or on a new LocalCluster of ``workers`` single-thread
    workers; returns ``(client, cluster or None)``."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler, timeout="30s"), None
    n = int(workers) if workers else (os.cpu_count() or 1)
    if n < 1:
        raise CampaignError("--workers must be >= 1")
    for k, v in THREAD_ENV.items():
        os.environ.setdefault(k, v)
    # The co-simulations run in the workers' child processes: the workers' own statistical
    # profiler and frequent system monitoring would only take CPU from them.
    with dask.config.set({"distributed.scheduler.allowed-failures": 1,
                          "distributed.worker.profile.enabled": False,
                          "distributed.admin.system-monitor.interval": "1s"}):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=":0", env=dict(THREAD_ENV),
                               silence_logs=40)
        client = Client(cluster)
    return client, cluster


def _execute(client: Any, spec: CampaignSpec, todo: list[RunSpec],
             systems: Mapping[str, SystemTemplate], files: Mapping[str, bytes],
             cols: list[str], csv_path: Path, outp: Path, n_done: int, n_total: int,
             quiet: bool, on_row: Callable[[dict[str, Any]], None] | None,
             timing: dict[str, Any]) -> list[dict[str, Any]]:
    from distributed import as_completed

    ckey = hashlib.sha256((spec.spec_hash + canonical(
        {k: t.components for k, t in systems.items()})).encode()).hexdigest()
    settings = run_settings(spec)
    t0 = time.perf_counter()
    plugin = CampaignPlugin(ckey, files, systems, settings)
    client.register_plugin(plugin, name=plugin.name)
    timing["setup_s"] = time.perf_counter() - t0
    timing["workers"] = _n_workers(client)
    timing["t_submit"] = time.perf_counter()
    timing["t_submit_epoch"] = time.time()
    nonce = os.urandom(4).hex()  # a fresh key per execution: never a cached result
    n = len(todo)
    futures = client.map(execute_run, [ckey] * n, [r.system_key for r in todo],
                         [r.run_id for r in todo], [r.params for r in todo], [settings] * n,
                         key=[f"cosim-run-{ckey[:10]}-{nonce}-{r.run_id}" for r in todo],
                         pure=False, retries=0)
    by_key = {f.key: r for f, r in zip(futures, todo)}
    bar = progress_bar(n_total, n_done, quiet)
    rows = []
    try:
        with open(csv_path, "a", newline="", encoding="utf-8") as f:
            w = csv.writer(f, lineterminator="\n")
            for fut in as_completed(futures):
                run = by_key[fut.key]
                try:
                    raw = fut.result()
                except Exception as e:  # KilledWorker, a worker-side bug
                    name = type(e).__name__
                    raw = {"status": "failed", "error": f"{name}: worker lost the run"
                           if name == "KilledWorker" else f"{name}: {e}".splitlines()[0],
                           "metrics": None, "t_end": math.nan, "steps": 0,
                           "sim_s": math.nan, "wall_s": math.nan, "worker": "", "log": ""}
                fut.release()
                if raw.get("log") and raw.get("status") == "failed":
                    (outp / "logs" / f"run_{run.run_id}.log").write_text(raw["log"])
                row = flatten_row(run, raw, spec)
                if "span" in raw:
                    timing.setdefault("spans", []).append((raw.get("worker", ""),
                                                           *raw["span"]))
                w.writerow([format_cell(row.get(c)) for c in cols])
                f.flush()
                rows.append(row)
                timing["t_last"] = time.perf_counter()  # the run phase ends at the last row
                timing["t_last_epoch"] = time.time()
                if on_row is not None:
                    on_row(row)
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix_str(row["status"])
    finally:
        if bar is not None:
            bar.close()
        for fut in futures:
            if not fut.done():
                fut.cancel()
        try:
            client.unregister_worker_plugin(plugin.name)
        except Exception:
            pass
    return rows

"""Evaluating controllers over uncertainty draws on the campaign's dask engine.

:func:`tuning_system` gives the system a tuning runs (the paper's arm loop written as an SSP
folder in the output, with a Sensor between the arm and the controller when ``[tune.sensor]``
is given; or the user's SSP); :class:`Evaluator` expands the search and the validation draws
with the campaign's own machinery (:func:`cosim.campaign.execute.prepare`: the controller axis
swaps the tuned, the start and the baseline controller FMUs into the controller component),
gives every draw its own sensor noise seed (the validation's disjoint from the search's) and
runs batches of (controller, draw, parameters) as tasks of the campaign's worker plugin
(:func:`cosim.campaign.execute.execute_run`: each in the worker's crash-isolating child).
"""

from __future__ import annotations

import hashlib
import math
import os
import shutil
import subprocess
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..campaign.execute import CampaignPlugin, execute_run, make_client, prepare, run_settings
from ..campaign.spec import (
    CampaignError,
    CampaignSpec,
    RunSpec,
    canonical,
    expand_runs,
    parse_spec,
)
from ..campaign.table import flatten_row
from ..campaign.values import resolve_system, validate_runs
from .spec import TuneError, TuneSpec, campaign_raw

__all__ = ["Draw", "Evaluator", "controller_fmu", "noise_seeds", "tuning_system",
           "validation_seed"]

#: System keys of the controller axis: the controller under tuning, the baseline.
TUNED, BASELINE = "tuned", "baseline"


@dataclass(frozen=True)
class Draw:
    """One uncertainty draw: its index, the FMU values it sets and its sensor noise seed."""

    index: int
    params: dict[str, Any]
    inputs: dict[str, Any]
    noise_seed: int | None


def validation_seed(seed: int) -> int:
    """The seed of the validation draws: another ``SeedSequence`` entropy than the search's
    (``seed``), so the plant draws of the two never share a stream."""
    return int(np.random.SeedSequence([seed, 1]).generate_state(1)[0])


def noise_seeds(seed: int, n_search: int, n_validation: int) -> tuple[list[int], list[int]]:
    """Sensor noise seeds of the search and the validation draws: distinct, the two sets
    disjoint (32-bit FMU integers in [0, 2**31 - 1])."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 2]))
    out: list[int] = []
    seen: set[int] = set()
    while len(out) < n_search + n_validation:
        s = int(rng.integers(0, 2**31 - 1))
        if s not in seen:
            seen.add(s)
            out.append(s)
    return out[:n_search], out[n_search:]


def _find_build_script() -> Path | None:
    for c in (Path.cwd() / "build_fmus.py", Path(__file__).resolve().parents[2] / "build_fmus.py"):
        if c.is_file():
            return c
    return None


def controller_fmu(name: str, spec: TuneSpec, out: Path) -> Path:
    """The FMU of a controller named in a spec: an .fmu path, a controller .toml (built into
    ``out/fmus`` once per TOML content: the native kind, FMI 2.0, where the host has gcc, else
    the pythonfmu kind; both kinds of one TOML behave the same), or a preset FMU name in
    fmu_dir (built there when a standard FMU is missing, as ``cosim sweep`` does)."""
    from ..campaign.values import _ensure_fmus

    if name.lower().endswith(".fmu"):
        return Path(name)
    if name.lower().endswith(".toml"):
        data = Path(name).read_bytes()
        tag = "Tuned" + hashlib.sha256(data).hexdigest()[:10]
        native = shutil.which("gcc") is not None
        path = out / "fmus" / ("native" if native else "") / f"{tag}.fmu"
        if not path.is_file():
            script = _find_build_script()
            if script is None:
                raise TuneError(f"building {name} needs build_fmus.py (not found)")
            kind = ["--native", "--fmi", "2"] if native else []
            proc = subprocess.run([sys.executable, str(script), "--config", name, "--name",
                                   tag, "--out", str(out / "fmus"), "--no-reference", *kind],
                                  capture_output=True, text=True)
            if proc.returncode:
                last = (proc.stderr.strip().splitlines() or ["no message"])[-1]
                raise TuneError(f"building the controller {name} failed: {last}")
        return path
    fname = name.replace("-", "")
    return _ensure_fmus(spec.fmu_dir, [fname])[fname]


def tuning_system(spec: TuneSpec, out: Path) -> Path:
    """The system's SSP: the user's, or the paper's arm loop written into ``out/system``
    (Controller, Arm with the paper's plant, Reference, and a Sensor when the spec has
    ``[tune.sensor]``)."""
    if not spec.paper:
        return Path(spec.system)
    from fmu_plant.declaration import PAPER_ARM

    from ..campaign.values import _ensure_fmus
    from ..engine.ssp import Connection, System, write_ssp
    from ..study.paper_ssp import paper_connections

    names = ["TwoLinkArm", "Reference"] + (["Sensor"] if spec.sensor else [])
    paths = _ensure_fmus(spec.fmu_dir, names)
    comps = {"Controller": controller_fmu(spec.controller, spec, out),
             "Arm": paths["TwoLinkArm"], "Reference": paths["Reference"]}
    cons = paper_connections()
    if spec.sensor:
        comps["Sensor"] = paths["Sensor"]
        rewired = []
        for c in cons:
            if c.start_element == "Arm" and c.end_element == "Controller":
                rewired.append(Connection("Arm", c.start_connector, "Sensor",
                                          c.start_connector))
                meas = c.start_connector.replace("[", "_meas[")
                rewired.append(Connection("Sensor", meas, "Controller", c.end_connector))
            else:
                rewired.append(c)
        cons = rewired
    params = {f"Arm.{k}": v for k, v in PAPER_ARM.items()}
    target = out / "system"
    if target.exists():
        shutil.rmtree(target)
    system = System(name="TunePaperLoop", components=comps, connections=cons,
                    parameters=params, start_time=0.0, stop_time=spec.stop_time)
    return write_ssp(target, system)


def _sensor_fixed(spec: TuneSpec, sensor_md: Any | None) -> dict[str, Any]:
    """``[tune.sensor]`` as values of the Sensor component's parameters (its noise_* and
    quantum_* parameters in declaration order, its delay)."""
    if not spec.sensor:
        return {}
    comp = spec.sensor_component
    if sensor_md is None:
        raise TuneError(f"spec: [tune.sensor] needs a component {comp!r} in the system "
                        "(name it with [tune] sensor_component)")
    names = [v.name for v in sensor_md.modelVariables if v.causality == "parameter"]
    out: dict[str, Any] = {}
    for key, prefix in (("noise_std", "noise_"), ("quantum", "quantum_")):
        if key not in spec.sensor:
            continue
        chans = [n for n in names if n.startswith(prefix)]
        vals = spec.sensor[key]
        if len(vals) != len(chans):
            raise TuneError(f"spec: [tune.sensor] {key}: {len(vals)} value(s) for the "
                            f"{len(chans)} measured channel(s) of {comp} "
                            f"({', '.join(chans)})")
        out.update({f"{comp}.{n}": v for n, v in zip(chans, vals)})
    if "delay" in spec.sensor:
        out[f"{comp}.delay"] = spec.sensor["delay"]
    return out


@dataclass
class Pending:
    """Submitted jobs whose rows :meth:`Evaluator.collect` has not read yet."""

    jobs: list
    futures: list
    ids: list
    params: list

    def release(self) -> None:
        """Drop the futures (cancels tasks not yet run)."""
        for f in self.futures:
            f.release()
        self.futures = []


class Evaluator:
    """Runs controllers over the search and validation draws on a dask client.

    Parameters
    ----------
    spec : TuneSpec
        The tuning spec.
    out : Path
        Output folder (the paper loop's SSP and built FMUs go there).
    controllers : mapping of str to path
        System key -> controller FMU (``tuned`` and ``baseline`` at least).
    """

    def __init__(self, spec: TuneSpec, out: Path, controllers: Mapping[str, Path]):
        self.spec = spec
        self.ssp = tuning_system(spec, out)
        self.controllers = {k: str(v) for k, v in controllers.items()}
        probe = self._campaign(spec.seed, 1, {})
        _, _, self.mds = resolve_system(probe, list(self.controllers), build=False)
        md = self.mds[TUNED]
        self.controller_md = md[spec.controller_component]
        sensor_md = md.get(spec.sensor_component)
        self.sensor = _sensor_fixed(spec, sensor_md)
        s_seeds, v_seeds = noise_seeds(spec.seed, spec.draws, spec.validation_draws)
        if not self.sensor or "seed" not in {v.name for v in sensor_md.modelVariables}:
            s_seeds, v_seeds = [None] * spec.draws, [None] * spec.validation_draws
        self.cspec = self._campaign(spec.seed, spec.draws, self.sensor, spec.draw_sampling)
        _, self.systems, self.files = prepare(self.cspec, build=False)
        self.settings = run_settings(self.cspec)
        self.channels = self.cspec.channels
        self.search = self._draws(spec.seed, spec.draws, s_seeds, spec.draw_sampling)
        self.validation = self._draws(validation_seed(spec.seed), spec.validation_draws,
                                      v_seeds)
        self.key = hashlib.sha256((self.cspec.spec_hash + canonical(
            {k: t.components for k, t in self.systems.items()})).encode()).hexdigest()
        self.client: Any = None
        self._own: tuple[Any, Any] | None = None
        self._run_id = 0

    def _campaign(self, seed: int, samples: int, fixed: Mapping[str, Any],
                  draw_sampling: str = "random") -> CampaignSpec:
        raw = campaign_raw(self.spec, seed, samples, self.controllers, self.ssp, dict(fixed),
                           draw_sampling)
        try:
            return parse_spec(raw, base=self.spec.base)
        except CampaignError as e:
            raise TuneError(str(e)) from None

    def _draws(self, seed: int, n: int, seeds: Sequence[int | None],
               draw_sampling: str = "random") -> list[Draw]:
        """The draws of one stream; the validation's are always independent (``random``),
        the search's may be a Latin hypercube (``[tune] draw_sampling``)."""
        cspec = self._campaign(seed, n, self.sensor, draw_sampling)
        runs = expand_runs(cspec)
        try:
            validate_runs(cspec, runs, self.mds)
        except CampaignError as e:
            raise TuneError(str(e)) from None
        comp = self.spec.sensor_component
        out = []
        for j, (r, s) in enumerate(zip([r for r in runs if r.system_key == TUNED], seeds)):
            params = dict(r.params)
            if s is not None:
                params[f"{comp}.seed"] = s
            inputs = {k: v for k, v in r.inputs.items() if k != "controller"}
            out.append(Draw(j, params, inputs, s))
        return out

    def check_values(self, params: Mapping[str, Any]) -> None:
        """Refuse controller values outside the FMU's declared range (before any run)."""
        comp = self.spec.controller_component
        run = RunSpec(0, TUNED, {}, {f"{comp}.{k}": v for k, v in params.items()})
        try:
            validate_runs(self.cspec, [run], self.mds)
        except CampaignError as e:
            raise TuneError(str(e)) from None

    # ---------------------------------------------------------------- dask
    def start(self, workers: int | None = None, scheduler: str | None = None,
              client: Any = None) -> None:
        """Connect (or start a LocalCluster) and register the worker plugin once."""
        if client is None:
            client, cluster = make_client(workers, scheduler)
            self._own = (client, cluster)
        self.client = client
        plugin = CampaignPlugin(self.key, self.files, self.systems, self.settings)
        client.register_plugin(plugin, name=plugin.name)
        self._plugin = plugin.name

    def close(self) -> None:
        """Unregister the plugin and stop a cluster this evaluator started."""
        if self.client is not None:
            try:
                self.client.unregister_worker_plugin(self._plugin)
            except Exception:
                pass
        if self._own is not None:
            client, cluster = self._own
            client.close()
            if cluster is not None:
                cluster.close()
            self._own = None
        self.client = None

    def n_workers(self) -> int:
        """Workers of the client (1 when unknown)."""
        try:
            return max(1, len(self.client.scheduler_info()["workers"]))
        except Exception:
            return 1

    def run(self, jobs: Sequence[tuple[str, Draw, Mapping[str, Any]]]) -> list[dict[str, Any]]:
        """Run ``(system key, draw, controller values)`` jobs as one batch of tasks; the
        flattened rows (metrics per channel, status) in the jobs' order."""
        return self.collect(self.submit(jobs))

    def submit(self, jobs: Sequence[tuple[str, Draw, Mapping[str, Any]]]) -> Pending:
        """Submit ``jobs`` as tasks and return at once; :meth:`collect` waits for their rows
        (the search keeps the next trials running while it records the last ones)."""
        comp = self.spec.controller_component
        n = len(jobs)
        ids = list(range(self._run_id, self._run_id + n))
        self._run_id += n
        params = [{**d.params, **{f"{comp}.{k}": v for k, v in p.items()}}
                  for _, d, p in jobs]
        nonce = os.urandom(4).hex()
        futures = self.client.map(execute_run, [self.key] * n, [k for k, _, _ in jobs], ids,
                                  params, [self.settings] * n,
                                  key=[f"cosim-tune-{self.key[:10]}-{nonce}-{i}" for i in ids],
                                  pure=False, retries=0)
        return Pending(list(jobs), futures, ids, params)

    def collect(self, pending: Pending) -> list[dict[str, Any]]:
        """Wait for the tasks of ``pending``; their flattened rows in the jobs' order (a task
        that raised, e.g. KilledWorker, is a failed row). The futures are released."""
        from distributed import wait

        try:
            wait(pending.futures)
            rows = []
            for (key, d, _), fut, rid, prm in zip(pending.jobs, pending.futures, pending.ids,
                                                  pending.params):
                try:
                    raw = fut.result()
                except Exception as e:  # KilledWorker, a worker-side bug
                    raw = {"status": "failed", "error": f"{type(e).__name__}: {e}"
                           .splitlines()[0], "metrics": None, "t_end": math.nan, "steps": 0}
                run = RunSpec(rid, key, dict(d.inputs), prm)
                rows.append(flatten_row(run, raw, self.cspec))
        finally:
            pending.release()
        return rows

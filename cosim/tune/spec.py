"""The tuning spec: reading and checking the ``[tune]`` tables of a TOML file.

Layout (every key is checked; an error names the file, the table and the key)::

    [tune]          system ("paper" or an SSP path), controller (a preset FMU name, an .fmu
                    or a controller .toml), controller_component, sensor_component, fmu_dir,
                    stop_time, step, ss_start, trials, seed, draws, draw_sampling ("random"
                    or "lhs": the search draws as a Latin hypercube; the validation draws
                    are always independent), validation_draws, sampler ("tpe", "cmaes",
                    "random"), batch, timeout_s
    [tune.space]    config field -> [lo, hi] or [lo, hi, "log"] ("lam" = every channel,
                    "lam[2]" = one)
    [tune.fixed], [tune.random], [tune.derived]
                    the uncertainty, in the campaign spec's syntax (cosim.campaign.spec)
    [tune.sensor]   noise_std, quantum (one value per measured channel), delay
    [tune.goal]     baseline, tracking_ratio, chattering_ratio, tv_ratio (the TV's own bound;
                    chattering_ratio's by default), quantile, penalty, or absolute bounds
                    rms_e_ss, chattering, tv_per_s
    [tune.metrics]  as a campaign's [metrics] (required for an SSP system)

The uncertainty tables are checked by the campaign's own parser (:func:`campaign_raw` builds
the campaign document the evaluations run).
"""

from __future__ import annotations

import hashlib
import math
import os
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from ..campaign.spec import (
    DEFAULT_FMU_DIR,
    DRAW_SAMPLINGS,
    CampaignError,
    _resolve_path,
    canonical,
    parse_spec,
    read_spec_toml,
)

__all__ = ["Goal", "SpaceParam", "TuneError", "TuneSpec", "SAMPLERS", "campaign_raw",
           "load_tune_spec", "parse_tune_spec"]

#: Optimisers of ``[tune] sampler`` (optuna's samplers).
SAMPLERS = ("tpe", "cmaes", "random")
_TUNE_KEYS = {"system", "controller", "controller_component", "sensor_component", "fmu_dir",
              "stop_time", "step", "ss_start", "trials", "seed", "draws", "draw_sampling",
              "validation_draws",
              "sampler", "batch", "timeout_s", "space", "fixed", "random", "derived", "sensor",
              "goal", "metrics"}
_GOAL_KEYS = {"baseline", "tracking_ratio", "chattering_ratio", "tv_ratio", "quantile",
              "penalty", "rms_e_ss", "chattering", "tv_per_s"}
_SENSOR_KEYS = {"noise_std", "quantum", "delay"}
#: Largest trial budget, draws per trial and validation draws.
MAX_TRIALS, MAX_DRAWS = 100_000, 10_000
_KEY = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(\[(\d+)(?:,(\d+))?\])?$")


class TuneError(CampaignError):
    """A tuning that cannot start (bad spec, missing FMU, changed spec on resume)."""


@dataclass(frozen=True)
class SpaceParam:
    """One entry of ``[tune.space]``: a config field (``lam``), optionally one channel
    (``index``: ``(2,)`` for ``lam[2]``, ``(1, 2)`` for ``gamma_g[1,2]``), its range."""

    key: str
    field: str
    index: tuple[int, ...]
    lo: float
    hi: float
    log: bool


@dataclass(frozen=True)
class Goal:
    """``[tune.goal]``: ratios to a baseline controller or absolute bounds."""

    baseline: str | None
    tracking_ratio: float | None
    chattering_ratio: float | None
    tv_ratio: float | None
    quantile: float
    penalty: float
    rms_e_ss: float | None
    chattering: float | None
    tv_per_s: float | None

    @property
    def relative(self) -> bool:
        """Whether the goal is stated relative to a baseline controller."""
        return self.baseline is not None


@dataclass
class TuneSpec:
    """A parsed tuning spec (see the module docstring)."""

    source: Path
    base: Path
    system: str | Path
    controller: str
    controller_component: str
    sensor_component: str
    fmu_dir: Path
    stop_time: float
    step: float
    ss_start: float
    trials: int
    seed: int
    draws: int
    validation_draws: int
    sampler: str
    batch: int | None
    timeout_s: float | None
    space: list[SpaceParam]
    fixed: dict[str, Any]
    random: dict[str, Any]
    derived: dict[str, Any]
    sensor: dict[str, Any]
    goal: Goal
    metrics: dict[str, Any]
    spec_hash: str
    raw: dict[str, Any] = field(default_factory=dict)
    #: the search draws: "random" (independent) or "lhs" (Latin hypercube over the draws)
    draw_sampling: str = "random"

    @property
    def paper(self) -> bool:
        """Whether the system is the paper's arm loop."""
        return self.system == "paper"


def load_tune_spec(path: str | os.PathLike) -> TuneSpec:
    """Read a tuning spec TOML file; :class:`TuneError` names the file and the key."""
    p = Path(path)
    raw = read_spec_toml(p, TuneError)
    try:
        return parse_tune_spec(raw, p)
    except CampaignError as e:
        msg = str(e)
        msg = msg[6:] if msg.startswith("spec: ") else msg
        raise TuneError(f"spec {p}: {msg}") from None


def _num(where: str, v: Any, lo: float | None = None, hi: float | None = None,
         integer: bool = False, open_lo: bool = False) -> float:
    ok = not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)
    if ok and integer:
        ok = int(v) == v
    if ok and lo is not None:
        ok = v > lo if open_lo else v >= lo
    if ok and hi is not None:
        ok = v <= hi
    if not ok:
        rng = f"{'(' if open_lo else '['}{lo if lo is not None else '-inf'}, " \
              f"{hi if hi is not None else 'inf'}]"
        kind = "an integer" if integer else "a number"
        raise TuneError(f"spec: {where} = {v!r}: expected {kind} in {rng}")
    return float(v)


def _space(table: dict[str, Any]) -> list[SpaceParam]:
    if not table:
        raise TuneError("spec: [tune.space] is empty: name at least one controller field, "
                        "e.g. lam = [1.0, 20.0, \"log\"]")
    out = []
    for key, v in table.items():
        m = _KEY.match(key)
        if not m:
            raise TuneError(f"spec: [tune.space] {key!r}: expected a controller field name, "
                            "optionally with a channel index (lam, lam[2], gamma_g[1,2])")
        where = f"[tune.space] {key}"
        ok = isinstance(v, list) and len(v) in (2, 3) and (len(v) == 2 or v[2] == "log")
        if not ok:
            raise TuneError(f"spec: {where} = {v!r}: expected [lo, hi] or [lo, hi, \"log\"]")
        lo, hi = _num(f"{where} lo", v[0]), _num(f"{where} hi", v[1])
        log = len(v) == 3
        if not lo < hi:
            raise TuneError(f"spec: {where}: lo = {lo!r} must be < hi = {hi!r}")
        if log and lo <= 0:
            raise TuneError(f"spec: {where}: a \"log\" range needs lo > 0, got {lo!r}")
        idx = tuple(int(g) for g in (m.group(3), m.group(4)) if g is not None)
        if any(i < 1 for i in idx):
            raise TuneError(f"spec: {where}: channel indices start at 1")
        out.append(SpaceParam(key, m.group(1), idx, lo, hi, log))
    return out


def _goal(g: dict[str, Any]) -> Goal:
    bad = set(g) - _GOAL_KEYS
    if bad:
        raise TuneError(f"spec: [tune.goal] has unknown key(s) {', '.join(sorted(bad))} "
                        f"(allowed: {', '.join(sorted(_GOAL_KEYS))})")
    absolute = {k: g[k] for k in ("rms_e_ss", "chattering", "tv_per_s") if k in g}
    baseline = g.get("baseline")
    if baseline is None and not absolute:
        baseline = "FSTC"
    if baseline is not None and absolute:
        raise TuneError("spec: [tune.goal] gives a baseline and absolute bounds "
                        f"({', '.join(absolute)}): use one of the two")
    if baseline is not None and not (isinstance(baseline, str) and baseline):
        raise TuneError(f"spec: [tune.goal] baseline = {baseline!r}: expected a controller "
                        "name (a preset FMU name) or an .fmu path")
    if baseline is None and "rms_e_ss" not in absolute:
        raise TuneError("spec: [tune.goal] absolute bounds need rms_e_ss (the tracking bound)")
    rel = {k: g[k] for k in ("tracking_ratio", "chattering_ratio", "tv_ratio") if k in g}
    if baseline is None and rel:
        raise TuneError(f"spec: [tune.goal] {', '.join(rel)} need a baseline")
    pos = {k: _num(f"[tune.goal] {k}", v, 0.0, open_lo=True) for k, v in {**absolute,
                                                                          **rel}.items()}
    return Goal(
        baseline=baseline,
        tracking_ratio=pos.get("tracking_ratio", 1.0) if baseline else None,
        chattering_ratio=pos.get("chattering_ratio", 1.0) if baseline else None,
        tv_ratio=pos.get("tv_ratio", pos.get("chattering_ratio", 1.0)) if baseline else None,
        quantile=_num("[tune.goal] quantile", g.get("quantile", 1.0), 0.0, 1.0, open_lo=True),
        penalty=_num("[tune.goal] penalty", g.get("penalty", 10.0), 0.0),
        rms_e_ss=pos.get("rms_e_ss"), chattering=pos.get("chattering"),
        tv_per_s=pos.get("tv_per_s"))


def _sensor(s: dict[str, Any]) -> dict[str, Any]:
    bad = set(s) - _SENSOR_KEYS
    if bad:
        raise TuneError(f"spec: [tune.sensor] has unknown key(s) {', '.join(sorted(bad))} "
                        f"(allowed: {', '.join(sorted(_SENSOR_KEYS))})")
    out: dict[str, Any] = {}
    for k in ("noise_std", "quantum"):
        if k not in s:
            continue
        v = s[k]
        if not isinstance(v, list) or not v:
            raise TuneError(f"spec: [tune.sensor] {k} = {v!r}: expected a list, one value "
                            ">= 0 per measured channel (the arm: q[1], q[2], dq[1], dq[2])")
        out[k] = [_num(f"[tune.sensor] {k}[{i + 1}]", x, 0.0) for i, x in enumerate(v)]
    if "delay" in s:
        out["delay"] = int(_num("[tune.sensor] delay", s["delay"], 0.0, 10_000.0, True))
    return out


def _table(t: dict[str, Any], key: str) -> dict[str, Any]:
    v = t.get(key, {})
    if not isinstance(v, dict):
        raise TuneError(f"spec: [tune.{key}] must be a table")
    return dict(v)


def parse_tune_spec(raw: dict[str, Any], source: Path) -> TuneSpec:
    """Build a :class:`TuneSpec` from the TOML document ``raw`` read from ``source``."""
    extra = set(raw) - {"tune"}
    if extra or "tune" not in raw:
        raise TuneError("spec: a tuning spec has one table, [tune] (and its sub-tables)"
                        + (f"; unknown: {', '.join(sorted(extra))}" if extra else ""))
    t = raw["tune"]
    if not isinstance(t, dict):
        raise TuneError("spec: [tune] must be a table")
    bad = set(t) - _TUNE_KEYS
    if bad:
        raise TuneError(f"spec: [tune] has unknown key(s) {', '.join(sorted(bad))} "
                        f"(allowed: {', '.join(sorted(_TUNE_KEYS))})")
    base = source.resolve().parent
    system = t.get("system", "paper")
    if not isinstance(system, str) or not system:
        raise TuneError(f"spec: [tune] system = {system!r}: \"paper\" or the path of an SSP")
    sys_val: str | Path = "paper" if system == "paper" else _path(system, base)
    if not isinstance(sys_val, str) and not sys_val.exists():
        raise TuneError(f"spec: [tune] system = {system!r}: {sys_val} not found")
    controller = t.get("controller", "IT2AFSTC")
    if not isinstance(controller, str) or not controller:
        raise TuneError(f"spec: [tune] controller = {controller!r}: a preset FMU name "
                        "(IT2AFSTC, FSTC, IT2AFSTCsmooth, ...), an .fmu or a controller .toml")
    controller = _controller_file("[tune] controller", controller, base)
    goal = _goal(_table(t, "goal"))
    if goal.baseline is not None:
        goal = replace(goal, baseline=_controller_file("[tune.goal] baseline", goal.baseline,
                                                       base))
    stop = _num("[tune] stop_time", t.get("stop_time", 10.0), 0.0, open_lo=True)
    step = _num("[tune] step", t.get("step", 1e-3), 0.0, open_lo=True)
    ss_start = _num("[tune] ss_start", t.get("ss_start", 0.25 * stop), 0.0)
    if ss_start >= stop:
        raise TuneError(f"spec: [tune] ss_start = {ss_start!r} must lie in [0, stop_time)")
    sampler = t.get("sampler", "tpe")
    if sampler not in SAMPLERS:
        raise TuneError(f"spec: [tune] sampler = {sampler!r}: one of {', '.join(SAMPLERS)}")
    draw_sampling = t.get("draw_sampling", "random")
    if draw_sampling not in DRAW_SAMPLINGS:
        raise TuneError(f"spec: [tune] draw_sampling = {draw_sampling!r}: one of "
                        f"{', '.join(DRAW_SAMPLINGS)}")
    timeout = t.get("timeout_s")
    names = {}
    for k in ("controller_component", "sensor_component"):
        v = t.get(k, k.split("_")[0].capitalize())
        if not isinstance(v, str) or not v or "." in v:
            raise TuneError(f"spec: [tune] {k} = {v!r}: a component name (no '.')")
        names[k] = v
    batch = t.get("batch")
    spec = TuneSpec(
        source=source, base=base, system=sys_val, controller=controller,
        controller_component=names["controller_component"],
        sensor_component=names["sensor_component"],
        fmu_dir=_resolve_path(str(t.get("fmu_dir", DEFAULT_FMU_DIR)), base), stop_time=stop,
        step=step, ss_start=ss_start,
        trials=int(_num("[tune] trials", t.get("trials", 50), 1, MAX_TRIALS, True)),
        seed=int(_num("[tune] seed", t.get("seed", 0), 0, 2**32 - 1, True)),
        draws=int(_num("[tune] draws", t.get("draws", 4), 1, MAX_DRAWS, True)),
        validation_draws=int(_num("[tune] validation_draws", t.get("validation_draws", 20),
                                  1, MAX_DRAWS, True)),
        sampler=sampler,
        batch=None if batch is None else int(_num("[tune] batch", batch, 1, 1024, True)),
        timeout_s=None if timeout is None else _num("[tune] timeout_s", timeout, 0.0,
                                                    7 * 86400, open_lo=True),
        space=_space(_table(t, "space")), fixed=_table(t, "fixed"),
        random=_table(t, "random"), derived=_table(t, "derived"),
        sensor=_sensor(_table(t, "sensor")), goal=goal,
        metrics=_table(t, "metrics"), spec_hash="", raw=dict(raw),
        draw_sampling=draw_sampling)
    if spec.paper and spec.metrics:
        raise TuneError("spec: [tune.metrics] applies to an SSP system (the paper loop's are "
                        "the controller's e[i] and u[i], the arm's q[i])")
    if spec.paper and spec.controller_component != "Controller":
        raise TuneError("spec: [tune] controller_component applies to an SSP system")
    for k in ("controller", f"{spec.sensor_component}.seed"):
        if k in spec.fixed or k in spec.random:
            raise TuneError(f"spec: [tune.fixed]/[tune.random] {k!r}: the tuner sets it")
    # the uncertainty tables through the campaign's parser: its errors name the key
    parse_spec(campaign_raw(spec, spec.seed, 1, {}), base=base)
    hashed = {k: v for k, v in t.items() if k not in ("trials", "validation_draws")}
    spec.spec_hash = hashlib.sha256(canonical(hashed).encode()).hexdigest()
    return spec


def _controller_file(key: str, value: str, base: Path) -> str:
    """A controller named by a ``.toml`` or ``.fmu`` path: made absolute against the spec's
    folder and required to exist; a preset name is returned as it is."""
    if not value.lower().endswith((".toml", ".fmu")):
        return value
    p = _path(value, base)
    if not p.is_file():
        raise TuneError(f"spec: {key} = {value!r}: {p} not found")
    return str(p)


def _path(value: str, base: Path) -> Path:
    q = Path(value).expanduser()
    return q if q.is_absolute() else (base / q).resolve()


def campaign_raw(spec: TuneSpec, seed: int, samples: int, controllers: dict[str, str],
                 ssp: str | Path = "system.ssp", fixed: dict[str, Any] | None = None,
                 draw_sampling: str = "random") -> dict[str, Any]:
    """The campaign document (:func:`cosim.campaign.spec.parse_spec`) of one set of draws:
    the system, the controllers swapped in, the uncertainty of the spec and ``fixed``."""
    metrics = dict(spec.metrics) if spec.metrics else {
        # the true error (the controller's own e[i] is of the measured, noisy q)
        "error": ["Reference.q_ref[1] - Arm.q[1]", "Reference.q_ref[2] - Arm.q[2]"],
        "control": ["Controller.u[1]", "Controller.u[2]"],
        "state": ["Arm.q[1]", "Arm.q[2]"], "sampled": ["Controller"]}
    camp: dict[str, Any] = {"name": "tune", "seed": int(seed), "samples": int(samples),
                            "stop_time": spec.stop_time, "step": spec.step,
                            "ss_start": spec.ss_start, "paired": True}
    if spec.timeout_s is not None:
        camp["timeout_s"] = spec.timeout_s
    if draw_sampling != "random":
        camp["draw_sampling"] = draw_sampling
    system: dict[str, Any] = {"ssp": str(ssp)}
    if spec.controller_component != "Controller":
        system["controller_component"] = spec.controller_component
    out = {"campaign": camp, "system": system, "fixed": {**spec.fixed, **(fixed or {})},
           "random": dict(spec.random), "derived": dict(spec.derived), "metrics": metrics}
    if controllers:
        out["controllers"] = dict(controllers)
    return out

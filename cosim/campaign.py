"""Parameter campaigns: many co-simulations of one system with varied parameters, on dask.

``cosim sweep SPEC.toml --out DIR [--workers N | --scheduler ADDRESS] [--resume]``

A campaign spec (TOML) names the system, the fixed settings and the varied ones::

    [campaign]
    name = "quick"
    seed = 7                 # root of the numpy SeedSequence of the random draws
    samples = 4              # random draws per grid point (default 1)
    stop_time = 2.0          # s
    step = 1e-3              # communication step h (s)
    ss_start = 0.5           # steady-state window start (default: 25 % of stop_time)
    paired = true            # draw j is the same at every grid point (common random numbers)
    timeout_s = 600          # wall-time limit of one run (optional)

    [system]
    paper_loop = true        # the paper's loop: Controller, Arm (TwoLinkArm), Reference
    controller = "IT2AFSTC"  # the controller FMU (IT2AFSTC | FSTC | FSMC | any <name>.fmu)
    fmu_dir = "dist"         # where the FMUs are (relative to the spec file or the cwd)
    # ssp = "system.ssp"     # ... or any SSP 1.0 system instead of the paper loop

    [fixed]                  # "Component.variable" = value (parameters or start values)
    "Arm.coriolis_paper" = true

    [grid]                   # varied on a grid: cartesian product (or mode = "zip")
    mode = "cartesian"
    controller = ["IT2AFSTC", "FSTC", "FSMC"]          # paper loop only
    "Reference.omega[1]" = {linspace = [0.5, 2.0, 4]}  # also logspace = [lo, hi, n]

    [random]                 # random draws, one value per run
    "Arm.q0[1]" = {dist = "uniform", low = -1.5708, high = 1.5708}
    "Arm.d_freq" = {dist = "normal", mean = 2.0, std = 0.3}
    dist_scale = {dist = "loguniform", low = 0.5, high = 3.0}   # auxiliary: no component

    [derived]                # computed from auxiliary names (arithmetic and math functions)
    "Arm.d_amp[1]" = "0.6 * dist_scale"

    [metrics]                # defaults for the paper loop shown
    error = ["Controller.e[1]", "Controller.e[2]"]
    control = ["Controller.u[1]", "Controller.u[2]"]
    state = ["Arm.q[1]", "Arm.q[2]"]
    sampled = ["Controller"]  # sampled-data components: their outputs shift one row back
    bound = 0.5               # bounded: max |e_i| over the last 75 % of the horizon below this
    diverge = 100.0           # diverged: a state beyond this (or non-finite)

Runs are numbered grid-major: run ``g * samples + j`` is grid point ``g``, draw ``j``.  Each
run's random values come from its own child of ``SeedSequence(seed)`` (child ``j`` when
``paired``, else child ``run_id``), drawn in declaration order, so the table does not depend on
the worker count or on the order in which runs finish.  Every value (fixed, grid, drawn or
derived) is checked before the first run: the variable must exist and be settable, lie within
the modelDescription's min/max, and pass physical sanity rules (masses, lengths and the
integrator sub-step > 0, ``m_i - |dm_i| > 0`` under mass variation, universe radii > 0).

Execution: a dask.distributed ``LocalCluster`` (``--workers``, default the core count, one
thread per worker, BLAS/OpenMP threads 1) or an existing cluster (``--scheduler``).  Workers
share no filesystem with the client: the FMU files travel as bytes inside a worker plugin,
each worker writes them once into its local directory, and each task carries only the run's
parameters and returns one row of scalars.  Results stream back with ``as_completed``.

Failure isolation: every dask worker runs its co-simulations in one long-lived child process
(``python -c "from cosim.campaign import _child_main; _child_main()"``) that keeps its
``Master`` objects (FMUs extracted and loaded once).  When an FMU segfaults or aborts, only
that child dies: the task that was running in it becomes a ``failed`` row naming the signal,
and the next task starts a fresh child.  This was chosen over dask's ``allowed-failures`` and
``KilledWorker`` because with task queuing a dying worker also holds tasks that never ran,
which would be blamed (or retried and killed again) with it; a child per worker blames
exactly the run that crashed, never restarts the worker, keeps the FMUs on the worker and adds
only a pipe round trip per run.  A worker that dies anyway (out of memory) still becomes a
``failed`` row: ``allowed-failures`` is set to 1 on a local cluster and ``KilledWorker`` is
caught.

Results in ``DIR``: ``results.csv`` (appended as runs finish, rewritten sorted by run id at the
end), ``results.npz`` (or ``results.parquet`` with pyarrow), ``campaign.json`` (spec hash,
counts, throughput), ``logs/`` (stderr of crashed runs), ``report.md`` and figures.  An
interrupted campaign continues with ``--resume`` from the rows already written; it refuses
when the spec's hash differs from the one recorded.
"""

from __future__ import annotations

import argparse
import ast
import csv
import hashlib
import io
import itertools
import json
import math
import os
import pickle
import select
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "CampaignError",
    "CampaignSpec",
    "RunSpec",
    "RandomVar",
    "load_spec",
    "parse_spec",
    "expand_runs",
    "validate_runs",
    "validate_names",
    "prepare",
    "resolve_system",
    "run_campaign",
    "read_table",
    "add_sweep_parser",
    "cmd_sweep",
    "STATUSES",
    "NONDETERMINISTIC_COLUMNS",
    "DEFAULT_FMU_DIR",
]

#: Row statuses (see the module docstring of :mod:`cosim.campaign`).
STATUSES = ("bounded", "unbounded", "diverged", "failed")
#: Columns that vary between identical campaigns (wall times, worker names).
NONDETERMINISTIC_COLUMNS = ("sim_s", "wall_s", "worker")
DEFAULT_FMU_DIR = "dist"
PAPER_FMUS = ("TwoLinkArm", "Reference")
_METRIC_KEYS = ("rms_e", "rms_e_ss", "max_e_ss", "iae", "tv_u", "tv_u_per_s_ss", "peak_u",
                "chattering_ss")
#: Per-run metrics combined over the joints: RMS over joints (and time) or max over joints.
_COMBINED = {"rms_e": "rms", "rms_e_ss": "rms", "max_e_ss": "max", "chattering_ss": "rms"}
_THREAD_ENV = {k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                                "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS")}


class CampaignError(Exception):
    """A campaign that cannot start (bad spec, bad value, missing FMU, changed spec)."""


# ============================================================================================
# spec


@dataclass(frozen=True)
class RandomVar:
    """One random draw: ``dist`` in {uniform, normal, loguniform} and its arguments."""

    name: str
    dist: str
    a: float
    b: float

    def draw(self, rng: np.random.Generator) -> float:
        """One value from ``rng``."""
        if self.dist == "uniform":
            return float(rng.uniform(self.a, self.b))
        if self.dist == "normal":
            return float(rng.normal(self.a, self.b))
        return float(math.exp(rng.uniform(math.log(self.a), math.log(self.b))))


@dataclass
class CampaignSpec:
    """A parsed campaign spec (see the module docstring for the TOML layout)."""

    name: str
    seed: int
    samples: int
    stop_time: float
    step: float
    ss_start: float
    paired: bool
    timeout_s: float | None
    paper_loop: bool
    controller: str | None
    fmu_dir: Path
    ssp: Path | None
    algorithm: str
    fixed: dict[str, Any]
    grid: dict[str, list[Any]]
    grid_mode: str
    random: list[RandomVar]
    derived: dict[str, str]
    error_vars: list[str]
    control_vars: list[str]
    state_vars: list[str]
    sampled: list[str]
    bound: float
    diverge: float
    spec_hash: str
    source: Path | None = None
    raw: dict[str, Any] = field(default_factory=dict)

    @property
    def varied(self) -> list[str]:
        """Names in the table's input columns: grid axes, random draws, derived values."""
        names = list(self.grid) + [r.name for r in self.random] + list(self.derived)
        return list(dict.fromkeys(names))


@dataclass
class RunSpec:
    """One run: id, system key (the controller for the paper loop), the table's input values
    and the FMU parameters (``"Comp.var" -> value``)."""

    run_id: int
    system_key: str
    inputs: dict[str, Any]
    params: dict[str, Any]


def _canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)


def load_spec(path: str | os.PathLike, fmu_dir: str | os.PathLike | None = None) -> CampaignSpec:
    """Read a campaign spec TOML file (relative paths resolve against its folder, then the
    current directory)."""
    try:
        import tomllib
    except ModuleNotFoundError:  # pragma: no cover - Python 3.10
        import tomli as tomllib
    p = Path(path)
    try:
        with open(p, "rb") as f:
            raw = tomllib.load(f)
    except OSError as e:
        raise CampaignError(f"spec {p}: {e.strerror or e}") from None
    except tomllib.TOMLDecodeError as e:
        raise CampaignError(f"spec {p}: invalid TOML: {e}") from None
    return parse_spec(raw, base=p.resolve().parent, source=p, fmu_dir=fmu_dir)


def _resolve_path(value: str, base: Path | None) -> Path:
    q = Path(value).expanduser()
    if q.is_absolute():
        return q
    cands = ([base / q] if base is not None else []) + [Path.cwd() / q]
    for c in cands:
        if c.exists():
            return c.resolve()
    return cands[-1]


def _table(raw: Mapping[str, Any], key: str) -> dict[str, Any]:
    t = raw.get(key, {})
    if not isinstance(t, dict):
        raise CampaignError(f"spec: [{key}] must be a table")
    return dict(t)


def _num(where: str, v: Any, positive: bool = False, integer: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise CampaignError(f"spec: {where} must be a finite number, got {v!r}")
    if integer and int(v) != v:
        raise CampaignError(f"spec: {where} must be an integer, got {v!r}")
    if positive and v <= 0:
        raise CampaignError(f"spec: {where} must be > 0, got {v!r}")
    return float(v)


def _axis_values(name: str, v: Any) -> list[Any]:
    if isinstance(v, list):
        if not v:
            raise CampaignError(f"spec: grid axis {name!r} is empty")
        return list(v)
    if isinstance(v, dict) and len(v) == 1 and next(iter(v)) in ("linspace", "logspace"):
        kind, args = next(iter(v.items()))
        if not (isinstance(args, list) and len(args) == 3):
            raise CampaignError(f"spec: grid axis {name!r}: {kind} = [start, stop, n]")
        lo = _num(f"grid {name} start", args[0])
        hi = _num(f"grid {name} stop", args[1])
        n = int(_num(f"grid {name} n", args[2], positive=True, integer=True))
        if kind == "linspace":
            return [float(x) for x in np.linspace(lo, hi, n)]
        if lo <= 0 or hi <= 0:
            raise CampaignError(f"spec: grid axis {name!r}: logspace bounds must be > 0")
        return [float(x) for x in np.geomspace(lo, hi, n)]
    raise CampaignError(f"spec: grid axis {name!r} must be a list or "
                        "{linspace|logspace = [start, stop, n]}")


def _random_var(name: str, v: Any) -> RandomVar:
    if not isinstance(v, dict) or "dist" not in v:
        raise CampaignError(f"spec: random {name!r} must be a table with dist = "
                            "uniform|normal|loguniform")
    dist = str(v["dist"]).lower().replace("-", "").replace("_", "")
    keys = {"uniform": ("low", "high"), "normal": ("mean", "std"),
            "loguniform": ("low", "high")}
    if dist not in keys:
        raise CampaignError(f"spec: random {name!r}: unknown dist {v['dist']!r} "
                            "(uniform, normal, loguniform)")
    ka, kb = keys[dist]
    extra = set(v) - {"dist", ka, kb}
    if extra or ka not in v or kb not in v:
        raise CampaignError(f"spec: random {name!r}: {dist} takes {ka} and {kb}"
                            + (f" (unknown {', '.join(sorted(extra))})" if extra else ""))
    a = _num(f"random {name} {ka}", v[ka])
    b = _num(f"random {name} {kb}", v[kb])
    if dist in ("uniform", "loguniform") and not a < b:
        raise CampaignError(f"spec: random {name!r}: low must be < high")
    if dist == "loguniform" and a <= 0:
        raise CampaignError(f"spec: random {name!r}: loguniform needs low > 0")
    if dist == "normal" and b <= 0:
        raise CampaignError(f"spec: random {name!r}: std must be > 0")
    return RandomVar(name, dist, a, b)


def parse_spec(raw: Mapping[str, Any], base: Path | None = None, source: Path | None = None,
               fmu_dir: str | os.PathLike | None = None) -> CampaignSpec:
    """Build a :class:`CampaignSpec` from the TOML document ``raw`` (a dict)."""
    known = {"campaign", "system", "fixed", "grid", "random", "derived", "metrics"}
    unknown = set(raw) - known
    if unknown:
        raise CampaignError(f"spec: unknown table(s) {', '.join(sorted(unknown))} "
                            f"(known: {', '.join(sorted(known))})")
    camp = _table(raw, "campaign")
    sysd = _table(raw, "system")
    bad = set(camp) - {"name", "seed", "samples", "stop_time", "step", "ss_start", "paired",
                       "timeout_s", "algorithm"}
    if bad:
        raise CampaignError(f"spec: [campaign] has unknown key(s) {', '.join(sorted(bad))}")
    bad = set(sysd) - {"paper_loop", "controller", "fmu_dir", "ssp"}
    if bad:
        raise CampaignError(f"spec: [system] has unknown key(s) {', '.join(sorted(bad))}")
    if "stop_time" not in camp:
        raise CampaignError("spec: [campaign] stop_time is required")
    stop = _num("campaign.stop_time", camp["stop_time"], positive=True)
    step = _num("campaign.step", camp.get("step", 1e-3), positive=True)
    ss_start = _num("campaign.ss_start", camp.get("ss_start", 0.25 * stop))
    if not 0 <= ss_start < stop:
        raise CampaignError(f"spec: campaign.ss_start {ss_start} must lie in [0, stop_time)")
    seed = int(_num("campaign.seed", camp.get("seed", 0), integer=True))
    if seed < 0:
        raise CampaignError("spec: campaign.seed must be >= 0")
    timeout = camp.get("timeout_s")
    timeout = None if timeout is None else _num("campaign.timeout_s", timeout, positive=True)

    ssp = sysd.get("ssp")
    paper = bool(sysd.get("paper_loop", ssp is None))
    if paper and ssp is not None:
        raise CampaignError("spec: [system] gives both paper_loop = true and ssp")
    if not paper and ssp is None:
        raise CampaignError("spec: [system] needs paper_loop = true or ssp = FILE")
    fdir = fmu_dir if fmu_dir is not None else sysd.get("fmu_dir", DEFAULT_FMU_DIR)
    fmu_path = _resolve_path(str(fdir), base)
    ssp_path = _resolve_path(str(ssp), base) if ssp is not None else None

    fixed = _table(raw, "fixed")
    gridt = _table(raw, "grid")
    mode = str(gridt.pop("mode", "cartesian")).lower()
    if mode not in ("cartesian", "zip"):
        raise CampaignError(f"spec: grid mode {mode!r}: use 'cartesian' or 'zip'")
    grid = {k: _axis_values(k, v) for k, v in gridt.items()}
    if mode == "zip" and len({len(v) for v in grid.values()}) > 1:
        lens = ", ".join(f"{k}: {len(v)}" for k, v in grid.items())
        raise CampaignError(f"spec: zipped grid axes differ in length ({lens})")
    random = [_random_var(k, v) for k, v in _table(raw, "random").items()]
    derived = {}
    aux = {k for k in [*fixed, *grid, *[r.name for r in random]] if "." not in k}
    for k, v in _table(raw, "derived").items():
        if not isinstance(v, str):
            raise CampaignError(f"spec: derived {k!r} must be an expression string")
        # evaluate once with every auxiliary name set to 1 to catch names and syntax now
        try:
            _eval_expr(v, {**{a: 1.0 for a in aux}, **{d: 1.0 for d in derived
                                                        if "." not in d}}, k)
        except CampaignError as e:
            if "fails" not in str(e):  # 1/0-style failures at the dummy point are fine
                raise
        derived[k] = v
    samples = int(_num("campaign.samples", camp.get("samples", 1), positive=True,
                       integer=True))
    names: dict[str, str] = {}
    for where, keys in (("fixed", fixed), ("grid", grid),
                        ("random", [r.name for r in random]), ("derived", derived)):
        for k in keys:
            if k in names:
                raise CampaignError(f"spec: {k!r} appears in both [{names[k]}] and [{where}]")
            names[k] = where
    if "controller" in names:
        if not paper:
            raise CampaignError("spec: 'controller' can vary in the paper loop only")
        if names["controller"] not in ("grid", "fixed"):
            raise CampaignError("spec: 'controller' can be fixed or on the grid only")
    controller = sysd.get("controller")
    if "controller" in fixed:
        controller = fixed.pop("controller")
    if paper and controller is None and "controller" not in grid:
        controller = "IT2AFSTC"

    met = _table(raw, "metrics")
    bad = set(met) - {"error", "control", "state", "sampled", "bound", "diverge"}
    if bad:
        raise CampaignError(f"spec: [metrics] has unknown key(s) {', '.join(sorted(bad))}")
    defaults = {"error": ["Controller.e[1]", "Controller.e[2]"],
                "control": ["Controller.u[1]", "Controller.u[2]"],
                "state": ["Arm.q[1]", "Arm.q[2]"], "sampled": ["Controller"]}
    mv = {}
    for k, d in defaults.items():
        v = met.get(k, d if paper else None)
        if v is None:
            raise CampaignError(f"spec: [metrics] {k} is required for an SSP system")
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise CampaignError(f"spec: [metrics] {k} must be a list of names")
        mv[k] = list(v)
    if len(mv["error"]) != len(mv["control"]) or not mv["error"]:
        raise CampaignError("spec: [metrics] error and control need the same, non-zero length")
    canon = {"campaign": camp, "system": {k: v for k, v in sysd.items() if k != "fmu_dir"},
             "fixed": dict(raw.get("fixed", {})), "grid": dict(raw.get("grid", {})),
             "random": dict(raw.get("random", {})), "derived": derived, "metrics": met}
    spec = CampaignSpec(
        name=str(camp.get("name", source.stem if source else "campaign")),
        seed=seed, samples=samples, stop_time=stop, step=step, ss_start=ss_start,
        paired=bool(camp.get("paired", True)), timeout_s=timeout, paper_loop=paper,
        controller=None if controller is None else str(controller), fmu_dir=fmu_path,
        ssp=ssp_path, algorithm=str(camp.get("algorithm", "gauss-seidel")), fixed=fixed,
        grid=grid, grid_mode=mode, random=random, derived=derived,
        error_vars=mv["error"], control_vars=mv["control"], state_vars=mv["state"],
        sampled=mv["sampled"], bound=_num("metrics.bound", met.get("bound", 0.5), True),
        diverge=_num("metrics.diverge", met.get("diverge", 100.0), True),
        spec_hash=hashlib.sha256(_canonical(canon).encode()).hexdigest(),
        source=source, raw=dict(raw),
    )
    n_steps = round(stop / step)
    if abs(n_steps * step - stop) > 1e-9 * max(1.0, stop):
        raise CampaignError(f"spec: stop_time {stop} is not a whole number of steps {step}")
    return spec


# ============================================================================================
# expressions of [derived]

_FUNCS: dict[str, Callable[..., float]] = {
    "sqrt": math.sqrt, "exp": math.exp, "log": math.log, "log10": math.log10, "sin": math.sin,
    "cos": math.cos, "tan": math.tan, "abs": abs, "min": min, "max": max,
}
_CONSTS = {"pi": math.pi, "e": math.e}
_BINOPS = {ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b,
           ast.Mult: lambda a, b: a * b, ast.Div: lambda a, b: a / b,
           ast.Pow: lambda a, b: a ** b, ast.Mod: lambda a, b: a % b}


def _eval_expr(expr: str, names: Mapping[str, Any], label: str) -> float:
    """Evaluate an arithmetic expression over ``names`` (no attribute access, no calls but
    the math functions listed in ``_FUNCS``)."""
    try:
        tree = ast.parse(expr, mode="eval")
    except SyntaxError as e:
        raise CampaignError(f"spec: derived {label}: invalid expression {expr!r} ({e.msg})") \
            from None

    def ev(node: ast.AST) -> float:
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) \
                and not isinstance(node.value, bool):
            return float(node.value)
        if isinstance(node, ast.Name):
            if node.id in names:
                v = names[node.id]
                if isinstance(v, bool) or not isinstance(v, (int, float)):
                    raise CampaignError(f"spec: derived {label}: {node.id} is not a number")
                return float(v)
            if node.id in _CONSTS:
                return _CONSTS[node.id]
            raise CampaignError(f"spec: derived {label}: unknown name {node.id!r} "
                                "(use auxiliary names from [grid]/[random]/[fixed])")
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            return _BINOPS[type(node.op)](ev(node.left), ev(node.right))
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            v = ev(node.operand)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) \
                and node.func.id in _FUNCS and not node.keywords:
            return float(_FUNCS[node.func.id](*[ev(a) for a in node.args]))
        raise CampaignError(f"spec: derived {label}: unsupported syntax in {expr!r}")

    try:
        return float(ev(tree))
    except (ArithmeticError, ValueError) as e:
        raise CampaignError(f"spec: derived {label}: {expr!r} fails ({e})") from None


# ============================================================================================
# runs


def _is_fmu_name(name: str) -> bool:
    return "." in name and name != "controller"


def expand_runs(spec: CampaignSpec) -> list[RunSpec]:
    """Every run of the campaign, in run-id order (grid-major, then draw)."""
    axes = list(spec.grid)
    if not axes:
        points: list[tuple[Any, ...]] = [()]
    elif spec.grid_mode == "zip":
        points = list(zip(*[spec.grid[a] for a in axes]))
    else:
        points = list(itertools.product(*[spec.grid[a] for a in axes]))
    n = len(points) * spec.samples
    children = np.random.SeedSequence(spec.seed).spawn(spec.samples if spec.paired else n)
    runs = []
    for g, point in enumerate(points):
        for j in range(spec.samples):
            rid = g * spec.samples + j
            values: dict[str, Any] = dict(spec.fixed)
            inputs: dict[str, Any] = {}
            for a, v in zip(axes, point):
                values[a] = v
                inputs[a] = v
            if spec.random:
                rng = np.random.default_rng(children[j if spec.paired else rid])
                for rv in spec.random:
                    x = rv.draw(rng)
                    values[rv.name] = x
                    inputs[rv.name] = x
            for k, expr in spec.derived.items():
                x = _eval_expr(expr, {kk: vv for kk, vv in values.items() if "." not in kk},
                               k)
                values[k] = x
                inputs[k] = x
            key = str(values.get("controller", spec.controller)) if spec.paper_loop else "ssp"
            params = {k: v for k, v in values.items() if _is_fmu_name(k)}
            runs.append(RunSpec(rid, key, inputs, params))
    return runs


# ============================================================================================
# system and validation


def _find_build_script() -> Path | None:
    for c in (Path.cwd() / "build_fmus.py", Path(__file__).resolve().parents[1] / "build_fmus.py"):
        if c.is_file():
            return c
    return None


def _ensure_fmus(fmu_dir: Path, names: Iterable[str], build: bool = True) -> dict[str, Path]:
    names = list(dict.fromkeys(names))
    paths = {n: fmu_dir / f"{n}.fmu" for n in names}
    missing = [n for n, p in paths.items() if not p.is_file()]
    if missing and build:
        script = _find_build_script()
        if script is not None:
            print(f"cosim sweep: building the FMUs into {fmu_dir} ({script.name})",
                  file=sys.stderr)
            r = subprocess.run([sys.executable, str(script), "--out", str(fmu_dir)],
                               capture_output=True, text=True, cwd=str(script.parent))
            if r.returncode != 0:
                raise CampaignError(f"building the FMUs failed:\n{r.stderr[-2000:]}")
        missing = [n for n, p in paths.items() if not p.is_file()]
    if missing:
        raise CampaignError(f"FMU(s) {', '.join(missing)} not found in {fmu_dir} "
                            "(build them with: python build_fmus.py --out "
                            f"{fmu_dir})")
    return paths


@dataclass
class _SystemTemplate:
    """A system whose components refer to FMU bytes by SHA-256 (portable to any worker)."""

    name: str
    components: dict[str, str]              # component -> sha256 of the FMU file
    connections: list[Any]
    parameters: dict[str, Any]
    start_time: float


def resolve_system(spec: CampaignSpec, keys: Iterable[str], build: bool = True
                   ) -> tuple[dict[str, _SystemTemplate], dict[str, bytes], dict[str, Any]]:
    """The campaign's systems (one per system key), the FMU files by hash and, per system
    key, the modelDescriptions by component (for validation)."""
    from .master import MasterError, extract_fmu, load_model_description
    from .ssp import SSPError, paper_connections, read_system

    keys = list(dict.fromkeys(keys))
    files: dict[str, bytes] = {}
    systems: dict[str, _SystemTemplate] = {}
    mds: dict[str, dict[str, Any]] = {}
    md_cache: dict[str, Any] = {}

    def add(path: Path) -> tuple[str, Any]:
        data = path.read_bytes()
        h = hashlib.sha256(data).hexdigest()
        files[h] = data
        if h not in md_cache:
            try:
                md_cache[h] = load_model_description(extract_fmu(path), path.name)
            except MasterError as e:
                raise CampaignError(str(e)) from None
        return h, md_cache[h]

    if spec.paper_loop:
        fname = {k: k if (spec.fmu_dir / f"{k}.fmu").is_file() else k.replace("-", "")
                 for k in keys}
        paths = _ensure_fmus(spec.fmu_dir, [*fname.values(), *PAPER_FMUS], build)
        for key in keys:
            comps = {"Controller": paths[fname[key]], "Arm": paths["TwoLinkArm"],
                     "Reference": paths["Reference"]}
            hashes, md = {}, {}
            for c, p in comps.items():
                hashes[c], md[c] = add(p)
            systems[key] = _SystemTemplate(f"PaperLoop-{key}", hashes, paper_connections(),
                                           {}, 0.0)
            mds[key] = md
    else:
        try:
            sysm = read_system(spec.ssp)
        except (SSPError, OSError) as e:
            raise CampaignError(f"system {spec.ssp}: {e}") from None
        hashes, md = {}, {}
        for c, p in sysm.components.items():
            hashes[c], md[c] = add(Path(p))
        systems["ssp"] = _SystemTemplate(sysm.name, hashes, list(sysm.connections),
                                         dict(sysm.parameters), float(sysm.start_time or 0.0))
        mds["ssp"] = md
    return systems, files, mds


def _bound(v: Any, attr: str) -> float | None:
    x = getattr(v, attr, None)
    if x is None:
        return None
    try:
        return float(x)
    except (TypeError, ValueError):
        return None


def _settable(v: Any) -> bool:
    if v.variability == "constant":
        return False
    if v.causality in ("parameter", "input"):
        return True
    return v.initial in ("exact", "approx")


#: Physical sanity: variable names -> (test, what it means).
_POSITIVE = {"m1": "a mass", "m2": "a mass", "l1": "a link length", "l2": "a link length",
             "substep": "an integrator sub-step", "q_range": "a universe radius",
             "dq_range": "a universe radius", "s_range": "a universe radius"}


def _value_ok(v: Any, value: Any, label: str) -> str | None:
    t = v.type
    if t == "Boolean":
        if not isinstance(value, bool):
            return f"{label} = {value!r} is not a Boolean"
        return None
    if t in ("Integer", "Enumeration"):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or int(value) != value:
            return f"{label} = {value!r} is not an integer"
    elif t == "Real":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f"{label} = {value!r} is not a number"
        if not math.isfinite(value):
            return f"{label} = {value!r} is not finite"
    else:
        return None
    lo, hi = _bound(v, "min"), _bound(v, "max")
    if lo is not None and value < lo:
        return f"{label} = {value!r} is below its modelDescription min {lo!r}"
    if hi is not None and value > hi:
        return f"{label} = {value!r} is above its modelDescription max {hi!r}"
    base = v.name
    if base in _POSITIVE and value <= 0:
        return f"{label} = {value!r} is outside its physical range (> 0: {_POSITIVE[base]})"
    return None


def validate_names(spec: CampaignSpec, mds: Mapping[str, Mapping[str, Any]]) -> None:
    """Check that every named variable exists and can be set, in every system of the
    campaign (raises :class:`CampaignError` naming it)."""
    for key, md in mds.items():
        varmap = {c: {v.name: v for v in m.modelVariables} for c, m in md.items()}
        for name in [*spec.fixed, *spec.grid, *[r.name for r in spec.random], *spec.derived]:
            if not _is_fmu_name(name):
                continue
            comp, _, vname = name.partition(".")
            if comp not in varmap:
                raise CampaignError(f"parameter {name!r}: unknown component {comp!r} "
                                    f"(components: {', '.join(varmap)})")
            v = varmap[comp].get(vname)
            if v is None:
                raise CampaignError(f"parameter {name!r}: component {comp} "
                                    f"({key if comp == 'Controller' else comp}) has no "
                                    f"variable {vname!r}")
            if not _settable(v):
                raise CampaignError(f"parameter {name!r}: cannot be set (causality "
                                    f"{v.causality}, variability {v.variability})")
        for var in [*spec.error_vars, *spec.control_vars, *spec.state_vars]:
            comp, _, vname = var.partition(".")
            if comp not in varmap or vname not in varmap[comp]:
                raise CampaignError(f"metrics variable {var!r} does not exist in system {key}")
        for comp in spec.sampled:
            if comp not in varmap:
                raise CampaignError(f"metrics.sampled: unknown component {comp!r}")


def validate_runs(spec: CampaignSpec, runs: Sequence[RunSpec],
                  mds: Mapping[str, Mapping[str, Any]]) -> None:
    """Check every value of every run before anything starts (see the module docstring).

    Raises
    ------
    CampaignError
        Naming the parameter (and the run) at fault.
    """
    validate_names(spec, mds)
    for run in runs:
        md = mds[run.system_key]
        varmap = {c: {v.name: v for v in m.modelVariables} for c, m in md.items()}
        for name, value in run.params.items():
            comp, _, vname = name.partition(".")
            msg = _value_ok(varmap[comp][vname], value, f"parameter {name}")
            if msg:
                raise CampaignError(f"{msg} (run {run.run_id}; rejected before the campaign "
                                    "starts)")
        # coupled rule: mass variation keeps m_i(t) = m_i + dm_i sin(w t) > 0
        for comp, vs in varmap.items():
            if {"m1", "dm1", "m2", "dm2"} <= set(vs):
                _check_mass_variation(run, comp, vs)


def _effective(run: RunSpec, comp: str, vs: Mapping[str, Any], n: str) -> Any:
    """Value of ``comp.n`` in ``run``: the run's, else the system's, else the start value."""
    k = f"{comp}.{n}"
    if k in run.params:
        return run.params[k]
    t = _SYSTEM_PARAMS.get(run.system_key, {}).get(k)
    if t is not None:
        return t
    start = vs[n].start
    if vs[n].type == "Boolean":
        return str(start).lower() in ("true", "1")
    return float(start) if start is not None else 0.0


def _check_mass_variation(run: RunSpec, comp: str, vs: Mapping[str, Any]) -> None:
    if "mass_variation" in vs and not _effective(run, comp, vs, "mass_variation"):
        return
    for i in (1, 2):
        m = float(_effective(run, comp, vs, f"m{i}"))
        dm = float(_effective(run, comp, vs, f"dm{i}"))
        if m - abs(dm) <= 0:
            name = f"{comp}.dm{i}" if f"{comp}.dm{i}" in run.params else f"{comp}.m{i}"
            raise CampaignError(
                f"parameter {name}: m{i} = {m!r} with mass variation amplitude dm{i} = "
                f"{dm!r} makes the mass non-positive (m{i} - |dm{i}| <= 0; run {run.run_id}; "
                "rejected before the campaign starts)")


_SYSTEM_PARAMS: dict[str, dict[str, Any]] = {}


# ============================================================================================
# worker side: plugin, child process, the task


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
                 systems: Mapping[str, _SystemTemplate],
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
            except _ChildDied:
                _CHILD.pop("child", None)

    def teardown(self, worker: Any = None) -> None:
        """Stop this worker's co-simulation child."""
        _stop_child()


class _ChildDied(Exception):
    def __init__(self, code: int | None, tail: str, timeout: bool = False):
        super().__init__(code)
        self.code, self.tail, self.timeout = code, tail, timeout


def _send(f: Any, obj: Any) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    f.write(struct.pack("<Q", len(data)) + data)
    f.flush()


def _recv_exact(fd: int, n: int, deadline: float | None) -> bytes | None:
    buf = bytearray()
    while len(buf) < n:
        if deadline is not None:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError
            r, _, _ = select.select([fd], [], [], left)
            if not r:
                raise TimeoutError
        chunk = os.read(fd, n - len(buf))
        if not chunk:
            return None
        buf += chunk
    return bytes(buf)


class _Child:
    """A long-lived co-simulation process (one per dask worker)."""

    def __init__(self, workdir: str):
        self.workdir = workdir
        fd, self.errpath = tempfile.mkstemp(prefix="cosim-child-", suffix=".log", dir=workdir)
        os.close(fd)
        self.err = open(self.errpath, "ab")  # O_APPEND: truncation between runs is safe
        env = dict(os.environ)
        env.update(_THREAD_ENV)
        env["PYTHONUNBUFFERED"] = "1"
        env["PYTHONFAULTHANDLER"] = "1"
        self.proc = subprocess.Popen(
            [sys.executable, "-c", "from cosim.campaign import _child_main; _child_main()"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self.err, cwd=workdir,
            env=env)

    def tail(self, n: int = 4000) -> str:
        try:
            with open(self.errpath, "rb") as f:
                f.seek(0, 2)
                size = f.tell()
                f.seek(max(0, size - n))
                return f.read().decode("utf-8", "replace")
        except OSError:
            return ""

    def call(self, msg: Any, timeout: float | None) -> Any:
        try:
            self.err.truncate(0)
        except OSError:
            pass
        try:
            _send(self.proc.stdin, msg)
            deadline = None if timeout is None else time.monotonic() + timeout
            fd = self.proc.stdout.fileno()
            head = _recv_exact(fd, 8, deadline)
            body = None if head is None else _recv_exact(fd, struct.unpack("<Q", head)[0],
                                                         deadline)
        except TimeoutError:
            self.kill()
            raise _ChildDied(None, self.tail(), timeout=True) from None
        except (BrokenPipeError, OSError):
            body = None
        if body is None:
            code = self.proc.wait()
            raise _ChildDied(code, self.tail())
        return pickle.loads(body)

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()

    def close(self) -> None:
        try:
            if self.proc.poll() is None:
                self.proc.stdin.close()
                try:
                    self.proc.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    self.kill()
        finally:
            self.err.close()
            try:
                os.unlink(self.errpath)
            except OSError:
                pass


def _stop_child() -> None:
    with _CHILD_LOCK:
        c = _CHILD.pop("child", None)
    if c is not None:
        c.close()


def _signal_name(code: int | None) -> str:
    if code is None:
        return "unknown"
    if code < 0:
        try:
            return f"signal {signal.Signals(-code).name}"
        except ValueError:
            return f"signal {-code}"
    return f"exit code {code}"


def _system_msg(campaign_key: str, system_key: str) -> dict[str, Any]:
    state = _WORKER_STATE[campaign_key]
    tpl = state["systems"][system_key]
    return {"system_key": f"{campaign_key}:{system_key}",
            "components": {c: state["paths"][h] for c, h in tpl.components.items()},
            "connections": tpl.connections, "parameters": tpl.parameters,
            "start_time": tpl.start_time, "name": tpl.name}


def _child_for(workdir: str) -> _Child:
    """This worker's child process (started when missing or dead); hold ``_CHILD_LOCK``."""
    child = _CHILD.get("child")
    if child is None or child.proc.poll() is not None:
        if child is not None:
            child.close()
        child = _Child(workdir)
        _CHILD["child"] = child
    return child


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
        try:
            row = child.call(msg, settings.get("timeout_s"))
        except _ChildDied as e:
            _CHILD.pop("child", None)
            try:
                child.close()
            except Exception:
                pass
            if e.timeout:
                err = f"timeout: the run exceeded {settings.get('timeout_s')} s and was killed"
            else:
                err = f"FMU crashed the co-simulation process ({_signal_name(e.code)})"
            row = {"status": "failed", "error": err, "log": e.tail, "t_end": math.nan,
                   "steps": 0, "sim_s": math.nan, "metrics": None}
    row["wall_s"] = time.perf_counter() - t0
    row["span"] = (started, time.time())
    row["run_id"] = run_id
    try:
        import socket

        row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    except Exception:  # pragma: no cover
        row["worker"] = str(os.getpid())
    return row


def _child_main() -> None:
    """Entry point of the co-simulation child: answer run requests on a private pipe."""
    out = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # anything an FMU prints goes to stderr, never into the protocol
    sys.stdout = sys.stderr
    inp = sys.stdin.buffer
    masters: dict[str, Any] = {}
    while True:
        head = inp.read(8)
        if len(head) < 8:
            return
        msg = pickle.loads(inp.read(struct.unpack("<Q", head)[0]))
        try:
            if msg.get("cmd") == "warm":
                _send(out, _warm(msg, masters))
                continue
            row = _simulate(msg, masters)
        except Exception as e:  # a bug or an unexpected error: a failed row, not a dead child
            row = {"status": "failed", "error": f"{type(e).__name__}: {e}".splitlines()[0],
                   "t_end": math.nan, "steps": 0, "sim_s": math.nan, "metrics": None,
                   "log": ""}
        _send(out, row)


def _warm(msg: dict[str, Any], masters: dict[str, Any]) -> dict[str, Any]:
    """Import the run-time modules and build a Master per system (inside the child)."""
    from .master import MasterError
    from .metrics import compute_metrics  # noqa: F401  (imports scipy.signal once)

    errors = {}
    for sm in msg["systems"]:
        try:
            _master_for({**sm, "settings": msg["settings"]}, masters)
        except MasterError as e:
            errors[sm["system_key"]] = str(e).splitlines()[0]
    return {"warm": True, "errors": errors}


def _master_for(msg: dict[str, Any], masters: dict[str, Any]) -> Any:
    from .master import Master
    from .ssp import System

    key = msg["system_key"]
    master = masters.get(key)
    if master is None:
        s = msg["settings"]
        system = System(name=msg["name"], components={c: Path(p) for c, p in
                                                      msg["components"].items()},
                        connections=msg["connections"], parameters=dict(msg["parameters"]),
                        start_time=msg["start_time"], stop_time=s["stop_time"])
        master = Master(system, step=s["step"], algorithm=s["algorithm"])
        masters[key] = master
    return master


def _simulate(msg: dict[str, Any], masters: dict[str, Any]) -> dict[str, Any]:
    """Run one co-simulation and classify it (runs inside the child process)."""
    from .master import MasterError

    s = msg["settings"]
    row: dict[str, Any] = {"metrics": None, "log": "", "error": "", "t_end": math.nan,
                           "steps": 0, "sim_s": math.nan}
    try:
        master = _master_for(msg, masters)
    except MasterError as e:
        row.update(status="failed", error=str(e).splitlines()[0])
        return row
    record = list(dict.fromkeys([*s["error"], *s["control"], *s["state"]]))
    t0 = time.perf_counter()
    try:
        # a run whose state leaves [-diverge, diverge] stops there (classified diverged below)
        res = master.run(stop_time=s["stop_time"], params=msg["params"], record=record,
                         quiet=True, stop_if=dict.fromkeys(s["state"], s["diverge"]))
    except MasterError as e:
        row.update(status="failed", error=str(e).splitlines()[0],
                   sim_s=time.perf_counter() - t0)
        return row
    row["sim_s"] = time.perf_counter() - t0
    row["steps"] = int(res.steps)
    return _classify(res, s, row)


def _classify(res: Any, s: Mapping[str, Any], row: dict[str, Any]) -> dict[str, Any]:
    """Status and metrics of one finished (or failed) master run."""
    from .metrics import compute_metrics
    from .results import sample_aligned

    data = res.data
    h = float(s["step"])
    t_stop = float(s["stop_time"])
    states = np.column_stack([data[v] for v in s["state"]]) if s["state"] else None
    row["t_end"] = float(data["time"][-1]) if len(data) else 0.0
    if states is not None and len(states):
        bad = ~np.isfinite(states) | (np.abs(states) > s["diverge"])
        if bad.any():
            k = int(np.argmax(bad.any(axis=1)))
            row.update(status="diverged", t_end=float(data["time"][k]),
                       error=f"|state| > {s['diverge']:g} or non-finite at "
                             f"t={float(data['time'][k]):.6g}")
            return row
    if not res.ok:
        fail = res.failure or {}
        first = (res.error or "failed").splitlines()[0]
        row["t_end"] = float(fail.get("time", row["t_end"]))
        if fail.get("status") == "NaN/inf":
            row.update(status="diverged", error=first)
        else:
            row.update(status="failed", error=first, log="\n".join(fail.get("log") or []))
        return row
    al = sample_aligned(data, s["sampled"])
    e = np.column_stack([al[v] for v in s["error"]])
    u = np.column_stack([al[v] for v in s["control"]])
    t = al["time"]
    if not (np.isfinite(e).all() and np.isfinite(u).all()):
        row.update(status="diverged", error="non-finite error or control")
        return row
    row["metrics"] = compute_metrics(t, e, u, h, s["ss_start"])
    window = t >= 0.25 * t_stop - 1e-9 * h
    peak = float(np.abs(e[window]).max()) if window.any() else math.inf
    row["status"] = "bounded" if peak < s["bound"] else "unbounded"
    return row


# ============================================================================================
# results table


def _columns(spec: CampaignSpec, n_joints: int) -> list[str]:
    cols = ["run_id", "controller"] if spec.paper_loop else ["run_id", "system"]
    cols += [v for v in spec.varied if v != "controller"]
    cols += ["status", "t_end", "steps"]
    for k in _METRIC_KEYS:
        if k in _COMBINED:
            cols.append(k)
        cols += [f"{k}[{i}]" for i in range(1, n_joints + 1)]
    cols += ["error", "sim_s", "wall_s", "worker"]
    return cols


def _fmt(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    return str(v)


def _flatten(run: RunSpec, row: Mapping[str, Any], spec: CampaignSpec) -> dict[str, Any]:
    out: dict[str, Any] = {"run_id": run.run_id}
    if spec.paper_loop:
        out["controller"] = run.system_key
    else:
        out["system"] = "ssp"
    for k, v in run.inputs.items():
        if k != "controller":
            out[k] = v
    out["status"] = row["status"]
    out["t_end"] = row.get("t_end", math.nan)
    out["steps"] = row.get("steps", 0)
    m = row.get("metrics")
    nj = len(spec.error_vars)
    for k in _METRIC_KEYS:
        vals = list(m[k]) if m else [math.nan] * nj
        if k in _COMBINED:
            a = np.asarray(vals, dtype=float)
            out[k] = float(np.sqrt(np.mean(a ** 2)) if _COMBINED[k] == "rms" else np.max(a))
        for i, v in enumerate(vals, 1):
            out[f"{k}[{i}]"] = float(v)
    out["error"] = row.get("error", "") or ""
    out["sim_s"] = row.get("sim_s", math.nan)
    out["wall_s"] = row.get("wall_s", math.nan)
    out["worker"] = row.get("worker", "")
    return out


def _parse_cell(s: str) -> Any:
    if s == "":
        return ""
    if s in ("true", "false"):
        return s == "true"
    try:
        return int(s)
    except ValueError:
        pass
    try:
        return float(s)
    except ValueError:
        return s


def read_table(path: str | os.PathLike) -> list[dict[str, Any]]:
    """Rows of a campaign ``results.csv`` (values typed: int, float, bool, str); a trailing
    partial line (an interrupted write) is dropped."""
    p = Path(path)
    text = p.read_text(encoding="utf-8")
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    rows = []
    reader = csv.DictReader(io.StringIO(text))
    for r in reader:
        if None in r or any(v is None for v in r.values()):
            continue
        rows.append({k: _parse_cell(v) for k, v in r.items()})
    return rows


def _write_csv(path: Path, cols: list[str], rows: Iterable[Mapping[str, Any]]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(cols)
        for r in rows:
            w.writerow([_fmt(r.get(c)) for c in cols])
    os.replace(tmp, path)


def _write_binary_table(out: Path, cols: list[str], rows: list[dict[str, Any]],
                        meta: Mapping[str, Any]) -> Path:
    arrays = {}
    for c in cols:
        vals = [r.get(c) for r in rows]
        if all(isinstance(v, bool) for v in vals) and vals:
            arrays[c] = np.array(vals, dtype=bool)
        elif all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in vals) \
                and vals:
            arrays[c] = np.array(vals, dtype=np.int64)
        elif all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
            arrays[c] = np.array(vals, dtype=np.float64)
        else:
            arrays[c] = np.array(["" if v is None else str(v) for v in vals], dtype=str)
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        dtype = [(c, a.dtype) for c, a in arrays.items()]
        table = np.empty(len(rows), dtype=dtype)
        for c, a in arrays.items():
            table[c] = a
        path = out / "results.npz"
        np.savez(path, table=table, columns=np.array(cols),
                 meta=np.array(json.dumps(dict(meta), default=str)))
        return path
    path = out / "results.parquet"  # pragma: no cover - pyarrow is not installed by default
    tbl = pa.table({c: arrays[c] for c in cols})
    tbl = tbl.replace_schema_metadata({"cosim": json.dumps(dict(meta), default=str)})
    pq.write_table(tbl, path)
    return path


# ============================================================================================
# client side


def _progress(total: int, initial: int, quiet: bool):
    if quiet:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        return None
    return tqdm(total=total, initial=initial, unit="run", desc="sweep", file=sys.stderr,
                disable=not sys.stderr.isatty())


def _settings(spec: CampaignSpec) -> dict[str, Any]:
    return {"stop_time": spec.stop_time, "step": spec.step, "algorithm": spec.algorithm,
            "ss_start": spec.ss_start, "error": spec.error_vars, "control": spec.control_vars,
            "state": spec.state_vars, "sampled": spec.sampled, "bound": spec.bound,
            "diverge": spec.diverge, "timeout_s": spec.timeout_s}


def prepare(spec: CampaignSpec, build: bool = True):
    """Expand and validate the runs and resolve the FMUs: everything a campaign checks
    before the first run. Returns ``(runs, systems, files)``."""
    if spec.paper_loop:
        keys = [str(c) for c in spec.grid.get("controller", [spec.controller])]
    else:
        keys = ["ssp"]
    systems, files, mds = resolve_system(spec, keys, build)
    for k, tpl in systems.items():
        _SYSTEM_PARAMS[k] = dict(tpl.parameters)
    validate_names(spec, mds)
    runs = expand_runs(spec)
    validate_runs(spec, runs, mds)
    return runs, systems, files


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
    cols = _columns(spec, len(spec.error_vars))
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
        if old.get("fmu_hashes") != fmu_hashes and not quiet:
            print("cosim sweep: warning: the FMUs differ from those of the first part of the "
                  "campaign", file=sys.stderr)
        if csv_path.exists():
            for r in read_table(csv_path):
                if isinstance(r.get("run_id"), int):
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
                            "ss_start": spec.ss_start, "step": spec.step}
    meta_path.write_text(json.dumps(meta, indent=2, default=str) + "\n")
    if not csv_path.exists() or not done:
        _write_csv(csv_path, cols, [])
    else:  # rewrite what was read (drops a partial last line) before appending
        _write_csv(csv_path, cols, [done[k] for k in sorted(done)])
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
                own_client, own_cluster = _make_client(workers, scheduler)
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
    _write_csv(csv_path, cols, rows)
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
    table_path = _write_binary_table(outp, cols, rows, {k: meta[k] for k in
                                                        ("name", "spec_hash", "runs")})
    meta["table"] = table_path.name
    meta_path.write_text(json.dumps(meta, indent=2, default=str) + "\n")
    if report and rows:
        from .campaign_report import write_report

        meta["report"] = str(write_report(outp))
    if not quiet:
        print(f"cosim sweep: {len(rows)}/{len(runs)} runs "
              f"({', '.join(f'{v} {k}' for k, v in counts.items())}) in {elapsed:.1f} s "
              f"-> {csv_path}", file=sys.stderr)
    return meta


def _n_workers(client: Any) -> int | None:
    try:
        return len(client.scheduler_info()["workers"])
    except Exception:
        return None


def _make_client(workers: int | None, scheduler: str | None):
    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler, timeout="30s"), None
    n = int(workers) if workers else (os.cpu_count() or 1)
    if n < 1:
        raise CampaignError("--workers must be >= 1")
    for k, v in _THREAD_ENV.items():
        os.environ.setdefault(k, v)
    # The co-simulations run in the workers' child processes: the workers' own statistical
    # profiler and frequent system monitoring would only take CPU from them.
    with dask.config.set({"distributed.scheduler.allowed-failures": 1,
                          "distributed.worker.profile.enabled": False,
                          "distributed.admin.system-monitor.interval": "1s"}):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=":0", env=dict(_THREAD_ENV),
                               silence_logs=40)
        client = Client(cluster)
    return client, cluster


def _execute(client: Any, spec: CampaignSpec, todo: list[RunSpec],
             systems: Mapping[str, _SystemTemplate], files: Mapping[str, bytes],
             cols: list[str], csv_path: Path, outp: Path, n_done: int, n_total: int,
             quiet: bool, on_row: Callable[[dict[str, Any]], None] | None,
             timing: dict[str, Any]) -> list[dict[str, Any]]:
    from distributed import as_completed

    ckey = hashlib.sha256((spec.spec_hash + _canonical(
        {k: t.components for k, t in systems.items()})).encode()).hexdigest()
    settings = _settings(spec)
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
    bar = _progress(n_total, n_done, quiet)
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
                row = _flatten(run, raw, spec)
                if "span" in raw:
                    timing.setdefault("spans", []).append((raw.get("worker", ""),
                                                           *raw["span"]))
                w.writerow([_fmt(row.get(c)) for c in cols])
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


# ============================================================================================
# CLI


def add_sweep_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``cosim sweep`` (handler :func:`cmd_sweep` stored as ``func``)."""
    p = subparsers.add_parser(
        "sweep", help="run a parameter campaign (grids, random draws) on dask",
        description="Run a campaign spec (TOML): one co-simulation per grid point and random "
                    "draw, on a local dask cluster or an existing scheduler; writes "
                    "results.csv/.npz, campaign.json and report.md with figures.")
    p.add_argument("spec", help="campaign spec (TOML)")
    p.add_argument("--out", required=True, help="output folder")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=None,
                   help="worker processes of the local cluster (default: the core count)")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="submit to an existing dask scheduler, e.g. tcp://host:8786")
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted campaign in --out (same spec only)")
    p.add_argument("--fmu-dir", default=None,
                   help="folder with the FMUs (overrides [system] fmu_dir)")
    p.add_argument("--no-report", action="store_true", help="skip report.md and figures")
    p.add_argument("--check", action="store_true",
                   help="expand and validate the runs, print the count, run nothing")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    p.set_defaults(func=cmd_sweep)
    return p


def cmd_sweep(args: argparse.Namespace) -> int:
    """Handler of ``cosim sweep``: 0 when every run finished (whatever its status), 2 when
    the campaign cannot start."""
    try:
        spec = load_spec(args.spec, fmu_dir=args.fmu_dir)
        if args.check:
            runs, _, _ = prepare(spec)
            print(f"{spec.name}: {len(runs)} runs, spec hash {spec.spec_hash[:12]}: ok")
            return 0
        meta = run_campaign(spec, args.out, workers=args.workers, scheduler=args.scheduler,
                            resume=args.resume, quiet=args.quiet, report=not args.no_report)
    except (CampaignError, OSError) as e:
        if getattr(args, "debug", False):
            raise
        print(f"cosim sweep: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"cosim sweep: interrupted; the rows written so far are in {args.out}; "
              "continue with --resume", file=sys.stderr)
        return 130
    return 0 if meta.get("complete") else 1


def _main(argv: list[str] | None = None) -> int:  # pragma: no cover - the lead wires cli.py
    ap = argparse.ArgumentParser(prog="cosim")
    sub = ap.add_subparsers(dest="command", required=True)
    add_sweep_parser(sub)
    args = ap.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":  # pragma: no cover
    # run the imported module, not __main__: dask pickles classes of __main__ by value
    from cosim.campaign import _main as _imported_main

    raise SystemExit(_imported_main())

"""Campaign specs: reading and checking the TOML, expanding it into runs.

Owns the spec's data (:class:`CampaignSpec`, :class:`RandomVar`, :class:`RunSpec`), its parsing
and checking (:func:`load_spec`, :func:`parse_spec`: every field named with its allowed range),
the safe arithmetic of ``[derived]`` and :func:`expand_runs` (grid-major numbering, one
``SeedSequence`` child per draw). The campaign's constants (statuses, columns) live here too,
as the lowest module of the room.
"""

from __future__ import annotations

import ast
import hashlib
import itertools
import json
import math
import os
import statistics
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "name_spec_file",
    "read_spec_toml",
    "DEFAULT_FMU_DIR",
    "NONDETERMINISTIC_COLUMNS",
    "PAPER_FMUS",
    "STATUSES",
    "CampaignError",
    "CampaignSpec",
    "RandomVar",
    "RunSpec",
    "canonical",
    "expand_runs",
    "is_fmu_name",
    "load_spec",
    "metric_terms",
    "parse_spec",
]
#: Row statuses (see the module docstring of :mod:`cosim.campaign`).
STATUSES = ("bounded", "unbounded", "diverged", "failed")
#: Columns that vary between identical campaigns (wall times, worker names).
NONDETERMINISTIC_COLUMNS = ("sim_s", "wall_s", "worker")
DEFAULT_FMU_DIR = "dist"
PAPER_FMUS = ("TwoLinkArm", "Reference")


class CampaignError(Exception):
    """A campaign that cannot start (bad spec, bad value, missing FMU, changed spec)."""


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

    def quantile(self, u: float) -> float:
        """The value at probability ``u`` in (0, 1) (the inverse of the distribution function:
        a stratified draw's value)."""
        if self.dist == "uniform":
            return float(self.a + (self.b - self.a) * u)
        if self.dist == "normal":
            return float(statistics.NormalDist(self.a, self.b).inv_cdf(u))
        la, lb = math.log(self.a), math.log(self.b)
        return float(math.exp(la + (lb - la) * u))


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
    #: SSP system: controller name -> FMU swapped into ``controller_component`` (the axis)
    controllers: dict[str, Path] = field(default_factory=dict)
    controller_component: str = "Controller"
    #: how the random draws are made: "random" (independent draws) or "lhs" (a Latin
    #: hypercube: each draw in its own of ``samples`` equal-probability strata of every variable)
    draw_sampling: str = "random"
    #: names and units of the metrics' channels (from the model descriptions, set by prepare)
    channels: dict[str, Any] = field(default_factory=dict)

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


def canonical(obj: Any) -> str:
    """Canonical JSON of ``obj`` (sorted keys, no spaces): what the spec hash is taken over."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)


def read_spec_toml(p: Path, error: type[Exception] = CampaignError) -> dict[str, Any]:
    """The TOML table of the spec file ``p``; ``error`` (CampaignError or a room's own) names
    the file and what is wrong: unreadable, invalid TOML, not UTF-8 (the byte and offset)."""
    try:
        import tomllib
    except ModuleNotFoundError:  # pragma: no cover - Python 3.10
        import tomli as tomllib
    try:
        with open(p, "rb") as f:
            return tomllib.load(f)
    except OSError as e:
        raise error(f"spec {p}: {e.strerror or e}") from None
    except tomllib.TOMLDecodeError as e:
        raise error(f"spec {p}: invalid TOML: {e}") from None
    except UnicodeDecodeError as e:
        raise error(f"spec {p}: not UTF-8 text (byte 0x{e.object[e.start]:02x} at "
                    f"offset {e.start}); a TOML file must be UTF-8") from None


def load_spec(path: str | os.PathLike, fmu_dir: str | os.PathLike | None = None) -> CampaignSpec:
    """Read a campaign spec TOML file (relative paths resolve against its folder, then the
    current directory)."""
    p = Path(path)
    raw = read_spec_toml(p)
    try:
        return parse_spec(raw, base=p.resolve().parent, source=p, fmu_dir=fmu_dir)
    except CampaignError as e:
        raise CampaignError(name_spec_file(str(e), p)) from None


def name_spec_file(message: str, path: str | os.PathLike) -> str:
    """``"spec: ..."`` -> ``"spec FILE: ..."`` (errors found after reading name the file)."""
    if message.startswith("spec: "):
        return f"spec {path}: {message[6:]}"
    return message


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
        if n > MAX_RUNS:
            raise CampaignError(f"spec: grid axis {name!r}: n = {n} must be in [1, {MAX_RUNS}]")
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


def _controllers(raw: Mapping[str, Any], base: Path | None, paper: bool,
                 grid: Mapping[str, list[Any]], fixed: Any) -> dict[str, Path]:
    """The controller FMUs an SSP system swaps in: ``[controllers]`` (name -> FMU path) and
    every ``.fmu`` path named by ``controller`` on the grid or fixed (named by its stem);
    paths resolve against the spec's folder."""
    table = _table(raw, "controllers")
    if paper and table:
        raise CampaignError("spec: [controllers] applies to an SSP system (the paper loop "
                            "names its controllers by FMU name in fmu_dir: [grid] controller)")
    out: dict[str, Path] = {}
    for name, path in table.items():
        if not isinstance(path, str) or not path.lower().endswith(".fmu"):
            raise CampaignError(f"spec: [controllers] {name} = {path!r}: expected the path "
                                "of an .fmu file (relative to the spec's folder)")
        if not name or "." in name or ":" in name:
            raise CampaignError(f"spec: [controllers] {name!r}: a controller name is "
                                "non-empty, without '.' or ':'")
        out[name] = _resolve_path(path, base)
    if paper:
        return out
    values = list(grid.get("controller", [])) + ([fixed] if fixed is not None else [])
    for v in values:
        if not isinstance(v, str):
            raise CampaignError(f"spec: controller {v!r}: expected a name of [controllers] "
                                "or the path of an .fmu file")
        if v in out:
            continue
        if not v.lower().endswith(".fmu"):
            raise CampaignError(f"spec: controller {v!r}: not a name of [controllers] "
                                f"({', '.join(out) or 'none given'}) nor an .fmu path")
        name = Path(v).stem
        p = _resolve_path(v, base)
        if name in out and out[name] != p:
            raise CampaignError(f"spec: controller {v!r}: the name {name!r} is already "
                                f"{out[name]} (give both in [controllers] under two names)")
        out[name] = p
    for name, p in out.items():
        if not p.is_file():
            raise CampaignError(f"spec: controller {name}: FMU {p} not found")
    return out


def _controller_name(value: str, controllers: Mapping[str, Path]) -> str:
    """The controller name of a ``controller`` value (a name, or an .fmu path's stem)."""
    return value if value in controllers else Path(value).stem


def parse_spec(raw: Mapping[str, Any], base: Path | None = None, source: Path | None = None,
               fmu_dir: str | os.PathLike | None = None) -> CampaignSpec:
    """Build a :class:`CampaignSpec` from the TOML document ``raw`` (a dict)."""
    known = {"campaign", "system", "fixed", "grid", "random", "derived", "metrics",
             "controllers"}
    unknown = set(raw) - known
    if unknown:
        raise CampaignError(f"spec: unknown table(s) {', '.join(sorted(unknown))} "
                            f"(known: {', '.join(sorted(known))})")
    camp = _table(raw, "campaign")
    sysd = _table(raw, "system")
    bad = set(camp) - {"name", "seed", "samples", "stop_time", "step", "ss_start", "paired",
                       "timeout_s", "algorithm", "draw_sampling"}
    if bad:
        raise CampaignError(f"spec: [campaign] has unknown key(s) {', '.join(sorted(bad))}")
    bad = set(sysd) - {"paper_loop", "controller", "fmu_dir", "ssp", "controller_component"}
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
    draw_sampling = camp.get("draw_sampling", "random")
    if draw_sampling not in DRAW_SAMPLINGS:
        raise CampaignError(f"spec: campaign.draw_sampling = {draw_sampling!r}: expected one of "
                            f"{', '.join(DRAW_SAMPLINGS)}")
    timeout = camp.get("timeout_s")
    timeout = None if timeout is None else _num("campaign.timeout_s", timeout, positive=True)
    if timeout is not None and timeout > 7 * 86400:
        raise CampaignError(f"spec: campaign.timeout_s = {timeout!r}: must be in (0, 604800] s")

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
    if "controller" in names and names["controller"] not in ("grid", "fixed"):
        raise CampaignError("spec: 'controller' can be fixed or on the grid only")
    controller = sysd.get("controller")
    if "controller" in fixed:
        controller = fixed.pop("controller")
    if paper and controller is None and "controller" not in grid:
        controller = "IT2AFSTC"
    component = sysd.get("controller_component", "Controller")
    if not isinstance(component, str) or not component or "." in component:
        raise CampaignError(f"spec: [system] controller_component = {component!r}: the name "
                            "of the SSP's controller component (a non-empty string without "
                            "'.'; default 'Controller')")
    if paper and "controller_component" in sysd:
        raise CampaignError("spec: [system] controller_component applies to an SSP system "
                            "only (the paper loop's is 'Controller')")
    controllers = _controllers(raw, base, paper, grid, controller)
    if controllers and not paper and "controller" in grid:
        grid["controller"] = [_controller_name(str(c), controllers) for c in grid["controller"]]
    elif controllers and not paper and controller is None:
        if mode == "zip" and grid:
            raise CampaignError("spec: with [grid] mode = 'zip', give the controller axis "
                                "as [grid] controller = [names of [controllers]]")
        grid = {"controller": list(controllers), **grid}
        names["controller"] = "grid"
    if not paper and controller is not None:
        controller = _controller_name(str(controller), controllers)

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
             "controllers": dict(raw.get("controllers", {})),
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
        spec_hash=hashlib.sha256(canonical(canon).encode()).hexdigest(),
        source=source, raw=dict(raw), controllers=controllers,
        controller_component=component, draw_sampling=draw_sampling,
    )
    _check_bounds(spec)
    return spec


#: Largest ``samples`` and largest number of runs (grid points x samples) of one campaign.
MAX_SAMPLES = 100_000
MAX_RUNS = 1_000_000
#: Wall-time limit of one run (s) when the spec gives no ``timeout_s``.
DEFAULT_TIMEOUT_S = 1800.0
_ALGORITHMS = ("gauss-seidel", "jacobi")
#: ``[campaign] draw_sampling``: independent draws, or a Latin hypercube over the draws
DRAW_SAMPLINGS = ("random", "lhs")


def _check_bounds(spec: CampaignSpec) -> None:
    """What a run would refuse, refused at parse time (naming the field and the range)."""
    from ..engine.bounds import check_step, check_steps

    try:
        check_step(spec.step, "campaign.step")
        check_steps(0.0, spec.stop_time, spec.step)
    except ValueError as e:
        raise CampaignError(f"spec: {e}") from None
    if spec.algorithm not in _ALGORITHMS:
        raise CampaignError(f"spec: campaign.algorithm = {spec.algorithm!r}: use one of "
                            f"{', '.join(_ALGORITHMS)}")
    if spec.samples > MAX_SAMPLES:
        raise CampaignError(f"spec: campaign.samples = {spec.samples}: must be in "
                            f"[1, {MAX_SAMPLES}]")
    points = 1
    if spec.grid:
        lens = [len(v) for v in spec.grid.values()]
        points = min(lens) if spec.grid_mode == "zip" else math.prod(lens)
    if points * spec.samples > MAX_RUNS:
        raise CampaignError(f"spec: {points} grid points x {spec.samples} samples = "
                            f"{points * spec.samples} runs exceed the limit of {MAX_RUNS}")
    if spec.timeout_s is None:
        spec.timeout_s = DEFAULT_TIMEOUT_S


# ============================================================================================
# expressions of [derived]

_FUNCS: dict[str, Callable[..., float]] = {
    "sqrt": math.sqrt, "exp": math.exp, "log": math.log, "log10": math.log10, "sin": math.sin,
    "cos": math.cos, "tan": math.tan, "abs": abs, "min": min, "max": max,
}
#: How many arguments each function takes: (fewest, most; None: any number).
_ARITY: dict[str, tuple[int, int | None]] = {
    "sqrt": (1, 1), "exp": (1, 1), "log": (1, 2), "log10": (1, 1), "sin": (1, 1),
    "cos": (1, 1), "tan": (1, 1), "abs": (1, 1), "min": (2, None), "max": (2, None),
}
_SIGNATURES = ("sqrt(x), exp(x), log(x[, base]), log10(x), sin(x), cos(x), tan(x), abs(x), "
               "min(a, b, ...), max(a, b, ...)")
#: Longest expression and deepest nesting of [derived] (a guard, far above any real use).
MAX_EXPR_CHARS, MAX_EXPR_DEPTH = 1000, 50


def _arity_error(name: str, n: int) -> str:
    lo, hi = _ARITY[name]
    want = f"{lo}" if lo == hi else (f"{lo} or more" if hi is None else f"{lo} to {hi}")
    return (f"{name}() takes {want} argument{'s' if want != '1' else ''}, got {n} "
            f"(the functions: {_SIGNATURES})")
_CONSTS = {"pi": math.pi, "e": math.e}
_BINOPS = {ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b,
           ast.Mult: lambda a, b: a * b, ast.Div: lambda a, b: a / b,
           ast.Pow: lambda a, b: a ** b, ast.Mod: lambda a, b: a % b}


def _eval_expr(expr: str, names: Mapping[str, Any], label: str) -> float:
    """Evaluate an arithmetic expression over ``names`` (no attribute access, no calls but
    the math functions listed in ``_FUNCS``)."""
    where = f"spec: derived {label}"
    if len(expr) > MAX_EXPR_CHARS:
        raise CampaignError(f"{where}: expression of {len(expr)} characters (at most "
                            f"{MAX_EXPR_CHARS})")
    try:
        tree = ast.parse(expr, mode="eval")
    except SyntaxError as e:
        raise CampaignError(f"{where}: invalid expression {expr!r} ({e.msg})") from None
    except (RecursionError, MemoryError):
        raise CampaignError(f"{where}: expression nested too deeply (at most "
                            f"{MAX_EXPR_DEPTH} levels)") from None

    def ev(node: ast.AST, depth: int = 0) -> float:
        if depth > MAX_EXPR_DEPTH:
            raise CampaignError(f"{where}: expression nested too deeply (at most "
                                f"{MAX_EXPR_DEPTH} levels)")
        if isinstance(node, ast.Expression):
            return ev(node.body, depth + 1)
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
            return _BINOPS[type(node.op)](ev(node.left, depth + 1), ev(node.right, depth + 1))
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            v = ev(node.operand, depth + 1)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) \
                and node.func.id in _FUNCS:
            name = node.func.id
            if node.keywords:
                raise CampaignError(f"{where}: {name}() takes no keyword arguments "
                                    f"(the functions: {_SIGNATURES})")
            lo, hi = _ARITY[name]
            n = len(node.args)
            if n < lo or (hi is not None and n > hi):
                raise CampaignError(f"{where}: {_arity_error(name, n)}")
            return float(_FUNCS[name](*[ev(a, depth + 1) for a in node.args]))
        if isinstance(node, ast.Call):
            raise CampaignError(f"{where}: unsupported syntax in {expr!r}: an unknown "
                                f"function (the functions: {_SIGNATURES})")
        raise CampaignError(f"{where}: unsupported syntax in {expr!r} (numbers, names, "
                            "+ - * / % **, parentheses and the listed functions)")

    try:
        return float(ev(tree))
    except (ArithmeticError, ValueError) as e:
        raise CampaignError(f"{where}: {expr!r} fails ({e or type(e).__name__})") from None
    except RecursionError:  # pragma: no cover - the depth guard comes first
        raise CampaignError(f"{where}: expression nested too deeply") from None


# ============================================================================================
# runs


def is_fmu_name(name: str) -> bool:
    """Whether a varied name is ``"Component.variable"`` (not auxiliary, not ``controller``)."""
    return "." in name and name != "controller"


def metric_terms(name: str) -> list[str]:
    """The variables of a ``[metrics]`` entry: ``"Comp.var"``, or the difference of two,
    ``"Reference.q_ref[1] - Arm.q[1]"`` (an error of the true output, not the measured one)."""
    parts = [x.strip() for x in name.split(" - ")]
    if len(parts) > 2 or not all(parts):
        raise CampaignError(f"spec: [metrics] {name!r}: a variable 'Comp.var' or a "
                            "difference 'A.x - B.y'")
    return parts


def _latin_hypercube(spec: CampaignSpec, n: int) -> list[np.ndarray]:
    """``draw_sampling = "lhs"``: per grid point (one for all when paired) a ``samples`` x
    ``len(random)`` Latin hypercube in (0, 1) (scipy.stats.qmc, scrambled, from the seed)."""
    from scipy.stats import qmc

    groups = 1 if spec.paired else n // spec.samples
    seeds = np.random.SeedSequence([spec.seed, 1]).spawn(groups)  # apart from the draws' own
    out = []
    for ss in seeds:
        gen = np.random.default_rng(ss)
        try:
            lhs = qmc.LatinHypercube(d=len(spec.random), rng=gen)
        except TypeError:  # scipy < 1.15 names it seed
            lhs = qmc.LatinHypercube(d=len(spec.random), seed=gen)
        u = lhs.random(spec.samples)
        out.append(np.clip(u, 1e-12, 1.0 - 1e-12))  # (0, 1): a normal's quantile is finite
    return out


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
    strata = _latin_hypercube(spec, n) if spec.draw_sampling == "lhs" else None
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
                for i, rv in enumerate(spec.random):
                    x = rv.draw(rng) if strata is None else rv.quantile(
                        strata[g % len(strata)][j, i])
                    values[rv.name] = x
                    inputs[rv.name] = x
            for k, expr in spec.derived.items():
                x = _eval_expr(expr, {kk: vv for kk, vv in values.items() if "." not in kk},
                               k)
                values[k] = x
                inputs[k] = x
            key = str(values.get("controller", spec.controller)) if spec.paper_loop else \
                str(values.get("controller", spec.controller or "ssp"))
            params = {k: v for k, v in values.items() if is_fmu_name(k)}
            runs.append(RunSpec(rid, key, inputs, params))
    return runs

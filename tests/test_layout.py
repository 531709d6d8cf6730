"""The layout's rules, read from the sources with ``ast``: rooms, circles, compatibility paths.

The rooms of ``cosim`` are ordered engine < study < campaign < tune < cli: a module imports only its
own room and the rooms below it, and no two modules import each other (directly or through a
chain). The model packages (``fmu_controller``, ``fmu_plant``: the math, the FMU declarations
and steppers) know no FMI: no module of theirs imports ``fmu_export``, ``pythonfmu``, ``fmpy``
or ``cosim`` at any level (module level, inside a function, a relative import reaching past the
package, ``importlib.import_module`` of a literal name); ``fmu_export`` stands above them and
below ``cosim``. Every import statement counts, wherever it is (``ast.walk``). The old import
paths users reach for still import.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("cosim", "fmu_export", "fmu_controller", "fmu_plant")
MODELS = ("fmu_controller", "fmu_plant")
#: What a model package may never import: the FMI side and everything above it.
ABOVE_MODELS = ("fmu_export", "pythonfmu", "fmpy", "cosim")
ROOMS = {"cosim.engine": 0, "cosim.study": 1, "cosim.campaign": 2, "cosim.tune": 3,
         "cosim.cli": 4, "cosim.__main__": 4}
#: compatibility shims at the top of cosim: above every room they re-export from
SHIMS = {"cosim.master", "cosim.ssp", "cosim.results", "cosim.metrics"}


def _modules() -> dict[str, Path]:
    mods = {}
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(f.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            mods[".".join(parts)] = f
    return mods


def _imports(name: str, path: Path, top_level_only: bool = False) -> set[str]:
    """Absolute names of the modules ``name`` imports (relative imports resolved)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    is_pkg = path.name == "__init__.py"
    base = name.split(".") if is_pkg else name.split(".")[:-1]
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    out: set[str] = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                if node.level - 1 >= len(base) + (0 if base else 1):
                    # past the top package (``from ..fmu_export import x`` in a bundle):
                    # the name it reaches is the module named
                    out.add(node.module or "")
                    continue
                pkg = base[: len(base) - (node.level - 1)]
                mod = ".".join(pkg + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.add(mod)
            out.update(f"{mod}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Call) and _is_dynamic_import(node) and node.args and \
                isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str):
            out.add(node.args[0].value)
    return out


def _is_dynamic_import(node: ast.Call) -> bool:
    f = node.func
    name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""
    return name in ("import_module", "__import__")


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    return {m: {i for i in _imports(m, p) if i in mods and i != m} for m, p in mods.items()}


def _room(mod: str) -> int | None:
    for prefix, rank in ROOMS.items():
        if mod == prefix or mod.startswith(prefix + "."):
            return rank
    return None


def test_import_resolution_sees_relative_imports():
    graph = _graph()
    assert "cosim.engine.safe_archive" in graph["cosim.engine.units"]
    assert "cosim.campaign.table" in graph["cosim.campaign.report"]
    assert "fmu_export.model_description" in graph["fmu_export.pythonfmu_adapter"]


def test_import_resolution_sees_every_import_statement(tmp_path):
    """Function-level imports, relative imports past the top and import_module of a literal
    all count (the rules below would otherwise miss an upward import)."""
    src = tmp_path / "fmu_plant" / "probe.py"
    src.parent.mkdir()
    src.write_text("import importlib\n"
                   "def f():\n    from fmu_export import build\n"
                   "    from ..fmu_export.pythonfmu_adapter import FmiAdapter\n"
                   "    return importlib.import_module('cosim.engine')\n")
    found = _imports("fmu_plant.probe", src)
    assert {"fmu_export", "fmu_export.pythonfmu_adapter", "cosim.engine"} <= found
    assert "fmu_controller.declaration" in _graph()["fmu_export.build"]  # inside a function


def test_no_import_circle():
    graph = _graph()
    state: dict[str, int] = {}
    cycles: list[list[str]] = []

    def visit(m: str, stack: list[str]) -> None:
        state[m] = 1
        for d in sorted(graph[m]):
            if state.get(d) == 1:
                cycles.append(stack[stack.index(d):] + [d])
            elif d not in state:
                visit(d, stack + [d])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    # a package importing its own submodules is not a circle unless they import it back
    real = [c for c in cycles if not all(c[i + 1].startswith(c[i] + ".") or
                                         c[i].startswith(c[i + 1] + ".")
                                         for i in range(len(c) - 1))]
    assert real == []


def test_lower_rooms_never_import_higher_ones():
    bad = []
    for m, deps in _graph().items():
        rank = _room(m)
        if rank is None:
            continue
        for d in deps:
            if d in SHIMS:
                bad.append((m, d))  # rooms use the rooms, not the shims
            elif (r := _room(d)) is not None and r > rank:
                bad.append((m, d))
    assert bad == []


def test_engine_knows_nothing_of_the_paper_or_the_models():
    for m, p in _modules().items():
        if m.startswith("cosim.engine"):
            deps = _imports(m, p)
            assert not any(d.startswith(("fmu_controller", "fmu_plant", "fmu_export",
                                         "cosim.study", "cosim.campaign")) for d in deps), m


def test_model_packages_never_import_fmi_code():
    """No upward import at any level: the model packages import nothing of fmu_export,
    pythonfmu, fmpy or cosim, anywhere in any module."""
    bad = []
    for m, p in _modules().items():
        if m.startswith(MODELS):
            bad += [(m, d) for d in sorted(_imports(m, p))
                    if d.split(".")[0] in ABOVE_MODELS]
    assert bad == []


def test_plant_borrows_nothing_from_the_controller():
    for m, p in _modules().items():
        if m.startswith("fmu_plant"):
            assert not any(d.startswith("fmu_controller") for d in _imports(m, p)), m


def test_fmu_export_stands_between_the_models_and_cosim():
    """fmu_export may import the model packages (downwards), never cosim; and what imports
    fmu_export is cosim or fmu_export itself, never a model package."""
    for m, p in _modules().items():
        deps = _imports(m, p)
        if m.startswith("fmu_export"):
            assert not any(d.split(".")[0] == "cosim" for d in deps), m
        if any(d.split(".")[0] == "fmu_export" for d in deps):
            assert m.startswith(("fmu_export", "cosim")), m


def test_the_fmu_slaves_live_in_fmu_export():
    mods = _modules()
    assert "fmu_export.fmu_slaves" in mods
    assert not any(m.startswith(MODELS) and m.endswith("fmu_slaves") for m in mods)


@pytest.mark.parametrize("module, names", [
    ("cosim.master", ["Master", "MasterError"]),
    ("cosim.ssp", ["System", "Connection", "write_ssp", "write_paper_ssp", "read_system"]),
    ("cosim.results", ["read_result", "sample_aligned"]),
    ("cosim.metrics", ["compute_metrics"]),
    ("fmu_controller.controllers", ["make_controller", "paper_config"]),
    ("fmu_controller.fuzzy", ["type_reduce"]),
    ("fmu_plant.arm", ["ArmParams", "ArmSimulator"]),
    ("fmu_plant.reference", ["SinusoidReference"]),
])
def test_compatibility_paths_still_import(module, names):
    mod = importlib.import_module(module)
    for n in names:
        assert hasattr(mod, n), f"{module}.{n}"


def test_shims_reexport_the_rooms_objects():
    from cosim.engine.master import Master
    from cosim.engine.ssp import write_ssp
    from cosim.master import Master as OldMaster
    from cosim.metrics import compute_metrics
    from cosim.ssp import write_paper_ssp
    from cosim.ssp import write_ssp as old_write_ssp
    from cosim.study.metrics import compute_metrics as new_compute_metrics
    from cosim.study.paper_ssp import write_paper_ssp as new_write_paper_ssp

    assert OldMaster is Master and old_write_ssp is write_ssp
    assert compute_metrics is new_compute_metrics and write_paper_ssp is new_write_paper_ssp

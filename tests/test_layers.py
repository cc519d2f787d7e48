"""The layers as the README draws them, checked on the source: the core imports nothing above it.

``graspgrid/`` (physics and geometry) must not import the CLI, the scheduler, the service,
the workers, Ray, FastAPI or uvicorn — at module level or inside a function. Inside the core,
each subpackage imports only the ones below it (:data:`CORE_LAYERS`). ``scheduler/`` must not
import ``workers/`` helpers (it may name the worker *tasks* it dispatches) and never
``service/``. No module imports itself back through others (no import cycles), anywhere.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN_IN_CORE = ("cli", "scheduler", "service", "workers", "ray", "fastapi", "uvicorn", "starlette")
# the Ray tasks dispatch submits
TASK_MODULES = {"workers.chunk_task", "workers.eval_task", "workers.benchmark_task", "workers.grasp_job_task"}
# The core's parts, bottom up: a part may import its own modules and those of lower rows, nothing of its row
# or above (filtering and simulation are siblings: neither imports the other).
CORE_LAYERS: tuple[tuple[str, ...], ...] = (
    ("errors",),
    ("validate",),  # the number checks every spec shares
    ("objects",),  # meshes in, their limits, the catalog, YCB downloads
    ("grippers",),  # the gripper description, gripper files, built-ins, the resolver
    ("geometry",),  # transforms, the SO(3) grid, the SE(3) grid
    ("filtering", "simulation"),  # FCL / certificate filters; MuJoCo
    ("samplers",),  # the paper's samplers
    ("io",),  # chunk files, pose files, exports, the object and results stores, viewer payloads
    ("scoring",),  # metrics, robustness, references, evaluations, grasp selection
    ("job_spec", "pipeline"),  # a grid job's spec; chunk processing
    ("planner",),  # what a job will cost, from a sample of it
    ("client",),  # the REST API's Python client: an adapter like cli/, on top (no core part may import it)
)
PACKAGES = ("graspgrid", "cli", "service", "scheduler", "workers")


def imported_modules(path: Path) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in the file, relative imports resolved."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = ".".join(path.relative_to(ROOT).with_suffix("").parts[:-1])
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.append((node.lineno, mod))
    return out


def _sources(pkg: str) -> list[Path]:
    return sorted((ROOT / pkg).rglob("*.py"))


def test_the_walker_sees_relative_and_function_level_imports(tmp_path, monkeypatch):
    f = ROOT / "graspgrid" / "samplers" / "base.py"
    mods = {m for _, m in imported_modules(f)}
    assert "graspgrid.filtering.exact" in mods  # a function-level, relative import


@pytest.mark.parametrize("path", _sources("graspgrid"), ids=lambda p: str(p.relative_to(ROOT)))
def test_core_imports_nothing_above_it(path):
    bad = [(line, m) for line, m in imported_modules(path) if m.split(".")[0] in FORBIDDEN_IN_CORE]
    assert not bad, f"{path.relative_to(ROOT)} imports {bad} (the core must stay free of the layers above it)"


@pytest.mark.parametrize("path", _sources("scheduler"), ids=lambda p: str(p.relative_to(ROOT)))
def test_scheduler_uses_no_worker_helpers_and_no_service(path):
    mods = imported_modules(path)
    bad = [(line, m) for line, m in mods if (m.startswith("workers") and m not in TASK_MODULES) or m.startswith("service")]
    assert not bad, f"{path.relative_to(ROOT)} imports {bad}"


@pytest.mark.parametrize("path", _sources("workers"), ids=lambda p: str(p.relative_to(ROOT)))
def test_workers_import_nothing_above_them(path):
    """Workers run the core on one chunk: the results store they write is the core's (graspgrid.io.results_store),
    and nothing of the scheduler, the service or the CLI is theirs to import."""
    bad = [(line, m) for line, m in imported_modules(path) if m.split(".")[0] in ("scheduler", "service", "cli")]
    assert not bad, f"{path.relative_to(ROOT)} imports {bad}"


def _core_part(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if parts[0] == "graspgrid" and len(parts) > 1 else None


RANK = {part: i for i, row in enumerate(CORE_LAYERS) for part in row}


def test_every_core_part_has_a_layer():
    parts = {p.relative_to(ROOT / "graspgrid").parts[0].removesuffix(".py") for p in _sources("graspgrid")} - {"__init__"}
    assert parts == set(RANK), f"add {sorted(parts - set(RANK))} to CORE_LAYERS (or drop {sorted(set(RANK) - parts)})"


@pytest.mark.parametrize("path", _sources("graspgrid"), ids=lambda p: str(p.relative_to(ROOT)))
def test_core_parts_import_only_the_layers_below(path):
    own = path.relative_to(ROOT / "graspgrid").parts[0].removesuffix(".py")
    bad = []
    for line, m in imported_modules(path):
        part = _core_part(m)
        if part is None or part == own:
            continue
        if part not in RANK or RANK[part] >= RANK[own]:
            bad.append((line, m))
    assert not bad, f"{path.relative_to(ROOT)} ({own}, layer {RANK[own]}) imports {bad}: a part imports only lower layers"


def _module_graph() -> tuple[list[str], dict[str, set[str]]]:
    """Every module of our packages and the modules of ours it imports (a package's ``__init__`` is the package)."""
    paths = {}
    for pkg in PACKAGES:
        for p in _sources(pkg):
            name = ".".join(p.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
            paths[name] = p
    edges: dict[str, set[str]] = {}
    for name, p in paths.items():
        out = set()
        for _, m in imported_modules(p):
            parts = m.split(".")
            while parts and ".".join(parts) not in paths:
                parts.pop()  # `from pkg.mod import name` names pkg.mod
            if parts and ".".join(parts) != name:
                out.add(".".join(parts))
        edges[name] = out
    return sorted(paths), edges


def test_the_walker_finds_a_cycle():
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    g = csr_matrix(([1, 1, 1], ([0, 1, 2], [1, 0, 0])), shape=(3, 3))  # 0 <-> 1, 2 -> 0
    n, labels = connected_components(g, directed=True, connection="strong")
    assert n == 2 and labels[0] == labels[1] != labels[2]


def test_no_import_cycles():
    """Strongly connected components of the import graph (function-level imports included) are single modules."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    names, edges = _module_graph()
    index = {n: i for i, n in enumerate(names)}
    rows = [index[a] for a in names for b in edges[a]]
    cols = [index[b] for a in names for b in edges[a]]
    g = csr_matrix(([1] * len(rows), (rows, cols)), shape=(len(names), len(names)))
    _, labels = connected_components(g, directed=True, connection="strong")
    groups: dict[int, list[str]] = {}
    for n, lab in zip(names, labels):
        groups.setdefault(int(lab), []).append(n)
    cycles = [sorted(g) for g in groups.values() if len(g) > 1]
    assert not cycles, f"import cycles: {cycles}"

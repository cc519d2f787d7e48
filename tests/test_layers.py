"""The layers as the README draws them, checked on the source: the core imports nothing above it.

``graspgrid/`` (physics and geometry) must not import the CLI, the scheduler, the service,
the workers, Ray, FastAPI or uvicorn — at module level or inside a function. ``scheduler/``
must not import ``workers/`` helpers (it may name the worker *tasks* it dispatches) and
never ``service/``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN_IN_CORE = ("cli", "scheduler", "service", "workers", "ray", "fastapi", "uvicorn", "starlette")
TASK_MODULES = {"workers.chunk_task", "workers.eval_task"}  # the Ray tasks dispatch submits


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

"""Shared fixtures. Real data lives in ../shared/data beside the project root; tests that need it skip when absent."""

from __future__ import annotations

from pathlib import Path

import pytest

PROJECT_ROOT = Path(__file__).resolve().parent.parent
SHARED_DATA = PROJECT_ROOT.parent / "shared" / "data"
YCB_DIR = SHARED_DATA / "ycb"


def _ycb_skip_reason() -> str | None:
    if not (YCB_DIR / "025_mug" / "textured.obj").is_file():
        return f"needs the YCB meshes of ../shared/data (not found at {YCB_DIR})"
    return None


@pytest.fixture(scope="session")
def ycb_path():
    """Callable name -> Path of a YCB mesh in ../shared/data/ycb; skips the test if the data is absent."""
    reason = _ycb_skip_reason()
    if reason:
        pytest.skip(reason)

    def path(name: str) -> Path:
        p = YCB_DIR / name / "textured.obj"
        if not p.is_file():
            pytest.skip(f"YCB object {name} not in {YCB_DIR}")
        return p

    return path


@pytest.fixture(scope="session")
def ycb_object(ycb_path):
    """Callable name -> GraspObject (cached per session)."""
    from graspgrid.objects.mesh import load_object

    cache: dict = {}

    def get(name: str):
        if name not in cache:
            cache[name] = load_object(ycb_path(name), name=name)
        return cache[name]

    return get


def pytest_collection_modifyitems(config, items):
    # Tests using the YCB fixtures carry the `ycb` marker automatically.
    for item in items:
        if {"ycb_path", "ycb_object"} & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.ycb)

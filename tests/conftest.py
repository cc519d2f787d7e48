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


def _shared_fixture_group(item) -> str | None:
    """The xdist group of a test that uses a fixture broader than a function and narrower than the session: its
    module (module- or class-scoped fixtures), or the package a package-scoped fixture is defined for."""
    info = getattr(item, "_fixtureinfo", None)
    group = None
    for defs in info.name2fixturedefs.values() if info is not None else ():
        scope = defs[-1].scope if defs else "function"
        if scope == "package":
            return defs[-1].baseid or item.nodeid.split("::")[0]
        if scope in ("module", "class"):
            group = item.nodeid.split("::")[0]
    return group


def pytest_collection_modifyitems(config, items):
    # Tests using the YCB fixtures carry the `ycb` marker automatically.
    for item in items:
        if {"ycb_path", "ycb_object"} & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.ycb)
    # `make test` and `make test-slow` run under `--dist loadgroup`: a test with an xdist_group goes to that group's
    # worker, any other test to whichever worker is free. The tests of a module with a module- or class-scoped fixture
    # (a controller, a finished job, a reference) form one group, and so do the modules of a package-scoped fixture's
    # package (tests/security's controller), so the fixture is built once; the rest spread test by test, so that no
    # one file is a long pole. An explicit xdist_group mark is kept as it is.
    if not config.pluginmanager.hasplugin("xdist"):  # `-p no:xdist`: no groups to give (the marker is xdist's)
        return
    groups: dict[str, str] = {}  # module path -> group
    for item in items:
        group, path = _shared_fixture_group(item), item.nodeid.split("::")[0]
        if group is not None and groups.get(path, path) == path:  # a package's group wins over the module's own
            groups[path] = group
    for item in items:
        group = groups.get(item.nodeid.split("::")[0])
        if group is not None and item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(group))
    # The modules with tests on the Ray cluster (controllers, jobs: the long ones) first, each in its own order, so
    # that the short tests fill in at the end.
    on_cluster = {item.nodeid.split("::")[0] for item in items if item.get_closest_marker("cluster") is not None}
    items.sort(key=lambda item: item.nodeid.split("::")[0] not in on_cluster)

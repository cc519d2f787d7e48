"""Fixtures of this test package: the shared loopback Ray cluster (tests/ray_helpers.py)."""

from tests.ray_helpers import ray_cluster, shutdown_cluster  # noqa: F401


def pytest_sessionfinish(session, exitstatus):
    shutdown_cluster()

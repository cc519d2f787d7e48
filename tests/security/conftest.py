"""Fixtures of the security tests: the shared loopback Ray cluster, and one controller (a real uvicorn
subprocess joined to it, token set) with small limits so that each finding is quick to provoke."""

from __future__ import annotations

import http.client
import json

import pytest

from tests.ray_helpers import TOKEN, ControllerProcess, ray_cluster, shutdown_cluster  # noqa: F401
from tests.service.test_api import box_ply  # the 5 x 5 x 10 cm box as PLY bytes

BODY_TIMEOUT_S = 2.0
CONFIRM_POSES = 200_000


def pytest_sessionfinish(session, exitstatus):
    shutdown_cluster()


@pytest.fixture(scope="package")
def controller(ray_cluster, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("security")
    c = ControllerProcess(
        tmp,
        ray_cluster.address,
        extra_env={
            "GRASPGRID_BODY_TIMEOUT_S": str(BODY_TIMEOUT_S),
            "GRASPGRID_CONFIRM_POSES": str(CONFIRM_POSES),
            "GRASPGRID_MAX_BODY_BYTES": str(8 << 20),
        },
    ).start()
    c.tmp = tmp
    yield c
    c.stop()


@pytest.fixture(scope="package")
def api(controller):
    with controller.client() as client:
        yield client


@pytest.fixture(scope="package")
def box_id(api):
    r = api.post("/v1/objects", params={"format": "ply", "name": "box"}, content=box_ply())
    assert r.status_code == 201, r.text
    return r.json()["object_id"]


class Connection:
    """One keep-alive HTTP/1.1 connection (http.client): requests on it go over the same socket."""

    def __init__(self, url: str, token: str | None = TOKEN):
        host, port = url.removeprefix("http://").split(":")
        self.conn = http.client.HTTPConnection(host, int(port), timeout=30)
        self.token = token

    def request(self, method: str, path: str, body: bytes | str | None = None, headers: dict | None = None) -> tuple[int, bytes, dict]:
        h = {"Authorization": f"Bearer {self.token}"} if self.token else {}
        h.update(headers or {})
        if isinstance(body, str):
            body = body.encode()
            h.setdefault("Content-Type", "application/json")
        self.conn.request(method, path, body=body, headers=h)
        r = self.conn.getresponse()
        return r.status, r.read(), dict(r.getheaders())

    def json(self, method: str, path: str, text: str) -> tuple[int, dict]:
        status, data, _ = self.request(method, path, text)
        return status, json.loads(data)

    def close(self) -> None:
        self.conn.close()

"""Security and input validation over HTTP: 401 everywhere but health, 413, 422 with reasons, 404s,
no path traversal through chunk downloads, and the server refusing to start without a token."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from tests.ray_helpers import PROJECT_ROOT, TOKEN

from .test_api import _job_body, api, box_ply, controller, object_id  # noqa: F401  (module fixtures)

pytestmark = pytest.mark.cluster


def _routes(api):
    schema = api.get("/openapi.json").json()
    for path, ops in schema["paths"].items():
        if path in ("/healthz", "/readyz"):
            continue
        for method in ops:
            yield method.upper(), path.replace("{object_id}", "0" * 16).replace("{job_id}", "0" * 32).replace("{chunk}", "0")


def test_every_route_but_health_needs_the_token(api, controller):
    routes = list(_routes(api)) + [("GET", "/openapi.json")]
    assert len(routes) >= 10
    with controller.client(token=None) as anon, controller.client(token=TOKEN[:-1] + "X") as wrong:
        for method, path in routes:
            for c in (anon, wrong):
                r = c.request(method, path)
                assert r.status_code == 401, (method, path, r.status_code)
                assert r.headers.get("www-authenticate") == "Bearer"
        r = anon.get("/v1/jobs", headers={"Authorization": f"Basic {TOKEN}"})
        assert r.status_code == 401
        for path in ("/healthz", "/readyz", "/docs"):  # /docs: a static page; the schema it loads needs the token
            assert anon.get(path).status_code == 200


def test_oversized_body_is_413(api):
    big = b"x" * (3 << 20)
    r = api.post("/v1/objects", params={"format": "stl"}, content=big)
    assert r.status_code == 413 and "GRASPGRID_MAX_BODY_BYTES" in r.json()["detail"]  # names the limit to raise

    def chunked():  # no Content-Length: the limit applies while streaming
        for _ in range(48):
            yield b"y" * (1 << 16)

    assert api.post("/v1/objects", params={"format": "stl"}, content=chunked()).status_code == 413


@pytest.mark.parametrize(
    "grid,chunk,needle",
    [
        ({"step": 0.0001, "so3_level": 0}, 256, "step"),
        ({"step": 0.02, "so3_level": 99}, 256, "so3_level"),
        ({"step": 0.02, "so3_level": 0}, 0, "chunk_size"),
        ({"step": "abc", "so3_level": 0}, 256, "step"),
        ({"step": 0.02, "so3_level": 0, "gripper": "robotiq"}, 256, "gripper"),
    ],
)
def test_grid_beyond_limits_is_422(api, object_id, grid, chunk, needle):
    r = api.post("/v1/jobs", json={"object_id": object_id, "grid": grid, "chunk_size": chunk})
    assert r.status_code == 422 and needle in r.text


def test_simulation_spec_is_validated(api, object_id):
    r = api.post("/v1/jobs", json=_job_body(object_id, simulate=True, simulation={"no_such_field": 1}))
    assert r.status_code == 422 and "simulation" in r.text.lower()


@pytest.mark.parametrize(
    "fmt,body,needle",
    [
        ("stl", b"garbage bytes, not a mesh", "STL"),
        ("obj", b"v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nf 1 2 3\n", "flat"),
        ("obj", b"v 0 0 0\nv 50 0 0\nv 0 50 0\nv 0 0 50\nf 1 2 3\nf 1 3 4\nf 1 4 2\nf 2 4 3\n", "millimetres"),
    ],
)
def test_bad_mesh_is_422_naming_the_problem(api, fmt, body, needle):
    r = api.post("/v1/objects", params={"format": fmt}, content=body)
    assert r.status_code == 422 and needle in r.json()["detail"], r.text


def test_bad_upload_params_are_422(api):
    assert api.post("/v1/objects", params={"format": "exe"}, content=box_ply()).status_code == 422
    assert api.post("/v1/objects", params={"format": "ply", "scale": -1}, content=box_ply()).status_code == 422
    assert api.post("/v1/objects", params={"format": "ply", "name": "../../etc"}, content=box_ply()).status_code == 422
    assert api.post("/v1/objects", params={"format": "ply"}, content=b"").status_code == 422


def test_unknown_ids_are_404(api, object_id):
    assert api.get("/v1/jobs/" + "f" * 32).status_code == 404
    assert api.get("/v1/jobs/not-a-job").status_code == 404
    assert api.post("/v1/jobs/" + "f" * 32 + "/cancel").status_code == 404
    assert api.get("/v1/jobs/" + "f" * 32 + "/results").status_code == 404
    assert api.get("/v1/objects/" + "0" * 16).status_code == 404
    assert api.post("/v1/jobs", json=_job_body("0" * 16)).status_code == 404


def test_chunk_download_takes_numbers_not_paths(api, object_id):
    job_id = api.post("/v1/jobs", json=_job_body(object_id, chunk_size=16384)).json()["job_id"]
    for bad in (
        "..%2F..%2Fledger.sqlite",
        "../../ledger.sqlite",
        "-1",
        "1.5",
        "0x1",
        "%2e%2e",
        "chunk-00000000.parquet",
        "99999999999999999999",
    ):
        r = api.get(f"/v1/jobs/{job_id}/chunks/{bad}")
        assert r.status_code in (404, 422), (bad, r.status_code)
        assert b"PAR1" not in r.content and b"SQLite" not in r.content
    assert api.get(f"/v1/jobs/{job_id}/chunks/123456").status_code == 404
    assert api.get("/v1/jobs/..%2F..%2Fobjects/chunks/0").status_code == 404


def test_refuses_to_start_without_token(tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith("GRASPGRID_")}
    env.update(GRASPGRID_LEDGER=str(tmp_path / "l.sqlite"), GRASPGRID_STORE=str(tmp_path / "s"))
    r = subprocess.run(
        [sys.executable, "-m", "cli.main", "serve", "--port", "0"], env=env, cwd=PROJECT_ROOT, capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 2 and "GRASPGRID_TOKEN" in r.stderr
    r = subprocess.run(
        [sys.executable, "-m", "cli.main", "serve"],
        cwd=PROJECT_ROOT,
        env={**env, "GRASPGRID_TOKEN": "short"},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and "16 characters" in r.stderr

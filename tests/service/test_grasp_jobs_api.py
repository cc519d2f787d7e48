"""``/v1/grasp-jobs`` over HTTP: a real uvicorn controller on the loopback Ray cluster runs the adaptive sampler's
batches on the workers; progress, the files read back, a controller restart mid-job, bad input (422 naming it)."""

from __future__ import annotations

import io
import time

import numpy as np
import pytest
import trimesh

from tests.ray_helpers import ControllerProcess

pytestmark = pytest.mark.cluster
ENV = {"GRASPGRID_MAX_GRASP_BUDGET_S": "900", "GRASPGRID_GRASP_SEARCH": "300"}
BOX = trimesh.creation.box(extents=(0.05, 0.05, 0.10))


@pytest.fixture(scope="module")
def controller(ray_cluster, tmp_path_factory):
    c = ControllerProcess(tmp_path_factory.mktemp("ctl"), ray_cluster.address, extra_env=ENV).start()
    yield c
    c.stop()


@pytest.fixture(scope="module")
def api(controller):
    with controller.client() as client:
        yield client


def _upload(api, mesh, name) -> str:
    r = api.post("/v1/objects", params={"format": "ply", "name": name}, content=trimesh.exchange.ply.export_ply(mesh, encoding="binary"))
    assert r.status_code == 201, r.text
    return r.json()["object_id"]


@pytest.fixture(scope="module")
def object_id(api):
    return _upload(api, BOX, "box")


def _wait(api, gid: str, timeout: float = 300) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        j = api.get(f"/v1/grasp-jobs/{gid}").json()
        if j["state"] not in ("queued", "running"):
            return j
        time.sleep(0.3)
    raise TimeoutError(gid)


def _npz(api, gid: str):
    r = api.get(f"/v1/grasp-jobs/{gid}/files/grasps.npz")
    assert r.status_code == 200, r.text
    return np.load(io.BytesIO(r.content))


def test_a_grasp_job_runs_on_the_workers_and_its_files_download(api, object_id):
    body = {"object_id": object_id, "n": 20, "budget_s": 600, "batch": 16, "seed": 2}
    r = api.post("/v1/grasp-jobs", json=body, headers={"Idempotency-Key": "gj-e2e"})
    assert r.status_code == 201, r.text
    gid = r.json()["grasp_job_id"]
    assert r.json()["state"] == "queued" and r.json()["progress"]["n"] == 20
    j = _wait(api, gid)
    p = j["progress"]
    assert j["state"] == "succeeded", j
    assert p["stop"] == "held" and p["held"] >= 20 and p["result"]["grasps"] == 20 and p["batches"] >= 2
    assert p["simulated"] <= 16 * p["batches"] and p["cpu_seconds"] > 0
    npz = _npz(api, gid)
    assert npz["transforms"].shape == (20, 4, 4) and set(npz["labels"].tolist()) == {1}
    h5 = api.get(f"/v1/grasp-jobs/{gid}/files/grasps.h5")
    assert h5.status_code == 200 and h5.content[:8] == b"\x89HDF\r\n\x1a\n"
    assert api.get(f"/v1/grasp-jobs/{gid}/files/secret.txt").status_code == 404
    # the same request with the same key: the same job, 200
    again = api.post("/v1/grasp-jobs", json=body, headers={"Idempotency-Key": "gj-e2e"})
    assert again.status_code == 200 and again.json()["grasp_job_id"] == gid
    # a grid-job id is not a grasp job
    assert api.get("/v1/grasp-jobs/" + "0" * 32).status_code == 404


@pytest.mark.parametrize(
    "change, reason",
    [
        ({"n": 0}, "n must be"),
        ({"n": -1}, "n must be"),
        ({"budget_s": 0}, "budget_s must be > 0"),
        ({"budget_s": 1000}, "budget_s must be in (0, 900]"),
        ({"batch": 0}, "batch must be"),
    ],
)
def test_bad_numbers_are_422_naming_the_field(api, object_id, change, reason):
    r = api.post("/v1/grasp-jobs", json={"object_id": object_id, "n": 10, "budget_s": 60, **change})
    assert r.status_code == 422 and reason in r.json()["detail"], r.text


def test_an_object_without_feasible_grasps_is_422_naming_the_candidates_tried(api):
    ball = _upload(api, trimesh.creation.icosphere(subdivisions=2, radius=0.07), "ball")  # wider than the Panda opens
    r = api.post("/v1/grasp-jobs", json={"object_id": ball, "n": 10, "budget_s": 60})
    assert r.status_code == 422 and "no feasible grasp for gripper 'franka_panda' after 300 candidates" in r.json()["detail"], r.text
    assert api.post("/v1/grasp-jobs", json={"object_id": "f" * 16, "n": 10, "budget_s": 60}).status_code == 404


@pytest.mark.slow
def test_a_job_resumes_after_a_controller_restart_with_the_same_grasps(ray_cluster, tmp_path):
    """Killed after its first batches, the controller restarts on the same ledger and store; the job finishes with
    exactly the grasps of the same request run without a restart (the workers replay the committed batches)."""
    body = {"n": 60, "budget_s": 900, "batch": 16, "seed": 7}
    c = ControllerProcess(tmp_path, ray_cluster.address, extra_env=ENV).start()
    try:
        with c.client() as api:
            oid = _upload(api, BOX, "box")
            gid = api.post("/v1/grasp-jobs", json={"object_id": oid, **body}).json()["grasp_job_id"]
            deadline = time.monotonic() + 120
            while api.get(f"/v1/grasp-jobs/{gid}").json()["progress"]["batches"] < 1:
                assert time.monotonic() < deadline
                time.sleep(0.2)
        c.kill()
        c = ControllerProcess(tmp_path, ray_cluster.address, extra_env=ENV, log_name="controller2.log").start()
        with c.client() as api:
            j = _wait(api, gid)
            assert j["state"] == "succeeded" and j["progress"]["result"]["grasps"] == 60, j
            resumed = _npz(api, gid)["transforms"]
            other = api.post("/v1/grasp-jobs", json={"object_id": oid, **body}).json()["grasp_job_id"]
            assert _wait(api, other)["state"] == "succeeded"
            np.testing.assert_array_equal(_npz(api, other)["transforms"], resumed)
    finally:
        c.stop()

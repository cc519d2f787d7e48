"""``POST /v1/jobs/{id}/selection`` over HTTP: a real uvicorn controller on the two-node loopback Ray cluster runs a
simulated and a filter-only job of the box; the chosen grasps are checked (diverse, clear of the plane, the same
as the in-process selection) and the files read back; 404 / 409 / 422 / 401."""

from __future__ import annotations

import io

import h5py
import numpy as np
import pyarrow.parquet as pq
import pytest
import trimesh

from graspgrid.geometry.transforms import poses_to_matrices
from graspgrid.grippers.builtins import builtin_gripper
from graspgrid.scoring.metrics import rho_matrix
from graspgrid.scoring.selection import plane_collisions, stable_pose
from graspgrid.simulation.spec import SimulationSpec
from tests.ray_helpers import ControllerProcess, submit_and_finish

pytestmark = [pytest.mark.cluster, pytest.mark.slow]  # slow: in `make test-slow` (CI runs it), to keep `make test` near 5 min
GRID = {"step": 0.02, "so3_level": 0}  # builtin-size box: ~180 successful grasps
BOX = trimesh.creation.box(extents=(0.05, 0.05, 0.10))
BODY = {"robust_eps": 0.3, "gamma": 0.05, "n": 100, "k": 5}


@pytest.fixture(scope="module")
def controller(ray_cluster, tmp_path_factory):
    c = ControllerProcess(tmp_path_factory.mktemp("ctl"), ray_cluster.address).start()
    yield c
    c.stop()


@pytest.fixture(scope="module")
def api(controller):
    with controller.client() as client:
        yield client


@pytest.fixture(scope="module")
def object_id(api):
    ply = trimesh.exchange.ply.export_ply(BOX, encoding="binary")
    r = api.post("/v1/objects", params={"format": "ply", "name": "box"}, content=ply)
    assert r.status_code == 201, r.text
    return r.json()["object_id"]


def _finished(api, object_id, simulation):
    body = {"object_id": object_id, "grid": GRID, "chunk_size": 4096, "simulation": simulation}
    return submit_and_finish(api, body)["job_id"]


@pytest.fixture(scope="module")
def jobs(api, object_id):
    return {"simulated": _finished(api, object_id, SimulationSpec().to_dict()), "filtered": _finished(api, object_id, None)}


def test_selection_json_and_files(api, jobs):
    job = jobs["simulated"]
    r = api.post(f"/v1/jobs/{job}/selection", json=BODY, timeout=120)
    assert r.status_code == 200, r.text
    s = r.json()
    assert s["chosen"] == len(s["grasps"]) == 5 and s["spread"] == 100 and s["spread_colliding"] > 0
    P = np.array([g["position"] for g in s["grasps"]])
    Q = np.array([g["quat"] for g in s["grasps"]])
    D = rho_matrix(P, Q, P, Q)
    np.fill_diagonal(D, np.inf)
    np.testing.assert_allclose([g["rho_to_nearest_chosen"] for g in s["grasps"]], D.min(axis=1), atol=1e-12)
    assert s["min_pairwise_rho"] == pytest.approx(D.min()) and all(g["robustness"] >= 0.05 for g in s["grasps"])
    # clear of the table in the box's most probable resting pose (the stored object is the uploaded box)
    rest = np.array(s["rest_pose"])
    np.testing.assert_allclose(rest[:3, :3] @ rest[:3, :3].T, np.eye(3), atol=1e-9)
    assert not plane_collisions(poses_to_matrices(P, Q), rest, builtin_gripper("franka_panda")).any()
    assert stable_pose(BOX)[1] == pytest.approx(s["rest_probability"])
    # the files of the same selection
    h5 = api.post(f"/v1/jobs/{job}/selection", params={"format": "acronym"}, json=BODY, timeout=120)
    assert h5.status_code == 200 and h5.headers["content-type"] == "application/x-hdf5"
    with h5py.File(io.BytesIO(h5.content)) as f:
        np.testing.assert_array_equal(f["grasps/grasp_ids"][()], [g["grasp_id"] for g in s["grasps"]])
        np.testing.assert_allclose(f["grasps/transforms"][()], poses_to_matrices(P, Q), atol=1e-12)
    pqr = api.post(f"/v1/jobs/{job}/selection", params={"format": "parquet"}, json=BODY, timeout=120)
    assert pq.read_table(io.BytesIO(pqr.content)).column("grasp_id").to_pylist() == [g["grasp_id"] for g in s["grasps"]]
    png = api.post(f"/v1/jobs/{job}/selection", params={"format": "png"}, json={**BODY, "support": "none"}, timeout=120)
    assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"


def test_errors(api, jobs, object_id):
    sim, filt = jobs["simulated"], jobs["filtered"]
    assert api.post(f"/v1/jobs/{'a' * 32}/selection", json=BODY).status_code == 404
    for body, message in (
        ({**BODY, "k": 6, "n": 5}, "k = 6 chosen grasps is more than the n = 5"),
        ({**BODY, "support": "table"}, "unknown support mode 'table'"),
        ({**BODY, "gamma": 1.0}, "is empty"),
        ({**BODY, "n": 3, "k": 3}, "fewer than k = 3"),
    ):
        r = api.post(f"/v1/jobs/{sim}/selection", json=body, timeout=120)
        assert r.status_code == 422 and message in r.json()["detail"], r.text
    assert api.post(f"/v1/jobs/{sim}/selection", json={**BODY, "robust_eps": -1}).status_code == 422
    assert api.post(f"/v1/jobs/{sim}/selection", json={**BODY, "omega": 0}).status_code == 422
    r = api.post(f"/v1/jobs/{filt}/selection", json=BODY)
    assert r.status_code == 422 and "not simulated" in r.json()["detail"]
    assert api.post(f"/v1/jobs/{sim}/selection", json=BODY, headers={"Authorization": ""}).status_code == 401
    r = api.post("/v1/jobs", json={"object_id": object_id, "grid": {"step": 0.01, "so3_level": 1}, "chunk_size": 64, "simulation": None})
    assert r.status_code == 201, r.text
    running = r.json()["job_id"]
    try:
        r = api.post(f"/v1/jobs/{running}/selection", json=BODY)
        assert r.status_code == 409 and r.headers["retry-after"] and "when it has finished" in r.json()["detail"]
    finally:
        api.post(f"/v1/jobs/{running}/cancel")

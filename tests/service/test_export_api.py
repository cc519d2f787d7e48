"""``GET /v1/jobs/{id}/export`` over HTTP: a real uvicorn controller on the two-node loopback Ray cluster runs a
simulated and a filter-only job of the box; the downloads are read back (h5py, json, numpy) and checked
against the job's counters; 404 / 409 / 422 / 401."""

from __future__ import annotations

import io
import json

import h5py
import numpy as np
import pytest
import trimesh

from graspgrid.simulation.spec import SimulationSpec
from tests.ray_helpers import ControllerProcess, submit_and_finish

pytestmark = [pytest.mark.cluster, pytest.mark.slow]  # slow: in `make test-slow` (CI runs it), to keep `make test` near 5 min
GRID = {"step": 0.03, "so3_level": 0}  # builtin box: a few hundred feasible poses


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
    ply = trimesh.exchange.ply.export_ply(trimesh.creation.box(extents=(0.05, 0.05, 0.10)), encoding="binary")
    r = api.post("/v1/objects", params={"format": "ply", "name": "box"}, content=ply)
    assert r.status_code == 201, r.text
    return r.json()["object_id"]


def _finished(api, object_id, simulation, chunk_size=1024):
    return submit_and_finish(api, {"object_id": object_id, "grid": GRID, "chunk_size": chunk_size, "simulation": simulation})


@pytest.fixture(scope="module")
def jobs(api, object_id):
    return {"simulated": _finished(api, object_id, SimulationSpec().to_dict()), "filtered": _finished(api, object_id, None)}


def test_acronym_download(api, jobs):
    j = jobs["simulated"]
    r = api.get(f"/v1/jobs/{j['job_id']}/export", params={"format": "acronym"})
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "application/x-hdf5"
    assert r.headers["content-disposition"] == f'attachment; filename="{j["job_id"]}.h5"'
    with h5py.File(io.BytesIO(r.content), "r") as f:
        labels = f["grasps/qualities/flex/object_in_gripper"][()]
        assert f["grasps/transforms"].shape == (j["poses"]["simulated"], 4, 4) == (j["poses"]["feasible"], 4, 4)
        assert labels.sum() == j["poses"]["succeeded"] > 0
        assert f.attrs["simulation_spec_hash"] == SimulationSpec().content_hash() and f.attrs["job_id"] == j["job_id"]
        assert f["object/file"][()].decode() == f"objects/{j['object_id']}.ply"


def test_graspgen_successes_and_npz_subsample(api, jobs):
    j = jobs["simulated"]
    r = api.get(f"/v1/jobs/{j['job_id']}/export", params={"format": "graspgen", "successes_only": True})
    assert r.status_code == 200 and r.headers["content-type"] == "application/json"
    assert r.headers["content-disposition"].endswith(f'filename="{j["job_id"]}-successes.json"')
    g = json.loads(r.content)
    assert all(g["grasps"]["object_in_gripper"]) and len(g["grasps"]["transforms"]) == j["poses"]["succeeded"]
    got = [api.get(f"/v1/jobs/{j['job_id']}/export", params={"format": "npz", "max": 40, "seed": 5}) for _ in range(2)]
    assert got[0].status_code == 200 and got[0].content == got[1].content
    z = np.load(io.BytesIO(got[0].content))
    assert z["transforms"].shape == (40, 4, 4) and set(np.unique(z["labels"])) <= {0, 1}


def test_errors(api, jobs, object_id):
    sim, filt = jobs["simulated"]["job_id"], jobs["filtered"]["job_id"]
    assert api.get(f"/v1/jobs/{'a' * 32}/export", params={"format": "npz"}).status_code == 404
    assert api.get(f"/v1/jobs/{sim}/export", params={"format": "csv"}).status_code == 422
    assert api.get(f"/v1/jobs/{sim}/export", params={"format": "npz", "max": 0}).status_code == 422
    r = api.get(f"/v1/jobs/{filt}/export", params={"format": "npz", "successes_only": True})
    assert r.status_code == 422 and "not simulated" in r.json()["detail"]
    r = api.get(f"/v1/jobs/{filt}/export", params={"format": "npz", "include_unsimulated": True})
    assert r.status_code == 200 and (np.load(io.BytesIO(r.content))["labels"] == -1).all()
    assert api.get(f"/v1/jobs/{sim}/export", params={"format": "npz"}, headers={"Authorization": ""}).status_code == 401
    r = api.post("/v1/jobs", json={"object_id": object_id, "grid": {"step": 0.01, "so3_level": 1}, "chunk_size": 64, "simulation": None})
    assert r.status_code == 201, r.text
    running = r.json()["job_id"]
    try:
        r = api.get(f"/v1/jobs/{running}/export", params={"format": "npz"})
        assert r.status_code == 409 and r.headers["retry-after"] and "export it when" in r.json()["detail"]
    finally:
        api.post(f"/v1/jobs/{running}/cancel")

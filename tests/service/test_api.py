"""End to end over HTTP: a real uvicorn controller subprocess on the two-node loopback Ray cluster.

Upload a mesh, submit a coarse-grid job, poll until done, read the dataset back (pyarrow,
DuckDB, pandas): rows equal the grid's feasible count exactly, ids unique, every checksum
matches the manifest; plus idempotent submission and cancel.
"""

from __future__ import annotations

import hashlib
import importlib.util
import time

import duckdb
import pandas as pd
import pyarrow.dataset as ds
import pytest
import trimesh

from graspgrid.catalog import resolve_object
from tests.ray_helpers import TINY, ControllerProcess, expected_feasible

pytestmark = pytest.mark.cluster


@pytest.fixture(scope="module")
def controller(ray_cluster, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ctl")
    c = ControllerProcess(tmp, ray_cluster.address, extra_env={"GRASPGRID_MAX_BODY_BYTES": str(2 << 20)}).start()
    c.tmp = tmp
    yield c
    c.stop()


@pytest.fixture(scope="module")
def api(controller):
    with controller.client() as client:
        yield client


def box_ply() -> bytes:
    return trimesh.exchange.ply.export_ply(trimesh.creation.box(extents=(0.05, 0.05, 0.10)), encoding="binary")


@pytest.fixture(scope="module")
def object_id(api):
    r = api.post("/v1/objects", params={"format": "ply", "name": "box"}, content=box_ply())
    assert r.status_code == 201, r.text
    return r.json()["object_id"]


def _job_body(object_id, **over):
    body = {"object_id": object_id, "grid": {"step": TINY["step"], "so3_level": TINY["so3_level"]},
            "chunk_size": TINY["chunk_size"]}
    body.update(over)
    return body


def _poll(api, job_id, timeout=180):
    seen = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        j = api.get(f"/v1/jobs/{job_id}").json()
        seen.append(j["chunks"]["done"])
        if j["state"] not in ("queued", "running"):
            return j, seen
        time.sleep(0.2)
    raise TimeoutError(job_id)


def test_upload_returns_content_hash_id(api, object_id):
    assert object_id == resolve_object("builtin:box").object_id  # same solid, same id
    meta = api.get(f"/v1/objects/{object_id}").json()
    assert meta["name"] == "box" and meta["volume"] == pytest.approx(2.5e-4, rel=1e-4)


def test_end_to_end_exact_results(api, controller, object_id):
    r = api.post("/v1/jobs", json=_job_body(object_id))
    assert r.status_code == 201, r.text
    job_id = r.json()["job_id"]
    j, seen = _poll(api, job_id)
    assert j["state"] == "succeeded", j
    assert seen == sorted(seen)  # progress never goes backwards
    want = expected_feasible()
    assert j["rows"] == j["poses"]["feasible"] == want
    assert j["chunks"] == {"total": 60, "done": 60, "failed": 0} and j["poses"]["enumerated"] == 15312
    assert j["throughput"] > 0 and j["eta_s"] is None

    m = api.get(f"/v1/jobs/{job_id}/results").json()
    assert m["rows"] == want and m["chunks_committed"] == 60 and len(m["chunks"]) == 60
    root = controller.tmp / "store" / "jobs" / job_id / "dataset"
    t = ds.dataset(root, format="parquet", partitioning="hive").to_table()
    ids = t.column("grasp_id").to_pylist()
    assert len(ids) == want and len(set(ids)) == want
    assert duckdb.sql(f"SELECT count(DISTINCT grasp_id) FROM read_parquet('{root}/**/*.parquet')").fetchall()[0][0] == want
    assert len(pd.read_parquet(root)) == want
    files = sorted(p.relative_to(root).as_posix() for p in root.rglob("*.parquet"))
    assert files == sorted(c["relpath"] for c in m["chunks"])  # no extra, no missing files
    for c in m["chunks"]:
        assert hashlib.sha256((root / c["relpath"]).read_bytes()).hexdigest() == c["sha256"]
    for c in m["chunks"][:3]:
        d = api.get(f"/v1/jobs/{job_id}/chunks/{c['chunk']}")
        assert d.status_code == 200 and hashlib.sha256(d.content).hexdigest() == c["sha256"]
        assert d.headers["content-type"] == "application/vnd.apache.parquet"
    page = api.get(f"/v1/jobs/{job_id}/results", params={"limit": 5, "offset": 10}).json()
    assert [c["chunk"] for c in page["chunks"]] == list(range(10, 15)) and page["rows"] == want
    listed = api.get("/v1/jobs", params={"state": "succeeded"}).json()["jobs"]
    assert job_id in {x["job_id"] for x in listed}
    stored = (controller.tmp / "store" / "jobs" / job_id / "manifest.json").read_text()
    assert '"rows": %d' % want in stored


def test_idempotency_key(api, object_id):
    h = {"Idempotency-Key": "retry-me-1"}
    a = api.post("/v1/jobs", json=_job_body(object_id, chunk_size=4096), headers=h)
    b = api.post("/v1/jobs", json=_job_body(object_id, chunk_size=4096), headers=h)
    assert (a.status_code, b.status_code) == (201, 200) and a.json()["job_id"] == b.json()["job_id"]
    c = api.post("/v1/jobs", json=_job_body(object_id, chunk_size=2048), headers=h)
    assert c.status_code == 409


def test_cancel(api, object_id):
    r = api.post("/v1/jobs", json=_job_body(object_id, chunk_size=8))
    job_id = r.json()["job_id"]
    c = api.post(f"/v1/jobs/{job_id}/cancel")
    assert c.status_code == 200 and c.json()["state"] == "cancelled" and c.json()["cancel_requested"]
    time.sleep(1.5)
    a = api.get(f"/v1/jobs/{job_id}").json()
    time.sleep(1.0)
    b = api.get(f"/v1/jobs/{job_id}").json()
    assert a["chunks"]["done"] == b["chunks"]["done"] < b["chunks"]["total"]


@pytest.mark.skipif(importlib.util.find_spec("graspgrid.simulation") is None, reason="graspgrid.simulation not built yet")
def test_simulation_job(api, controller, object_id):
    from graspgrid.simulation.spec import SimulationSpec

    body = _job_body(object_id, chunk_size=4096, simulation=SimulationSpec().to_dict())
    r = api.post("/v1/jobs", json=body)
    assert r.status_code == 201, r.text
    j, _ = _poll(api, r.json()["job_id"], timeout=300)
    assert j["state"] == "succeeded", j
    assert j["poses"]["simulated"] == j["poses"]["feasible"] == j["rows"] > 0
    assert 0 <= j["poses"]["succeeded"] <= j["poses"]["simulated"]
    root = controller.tmp / "store" / "jobs" / j["job_id"] / "dataset"
    t = ds.dataset(root, format="parquet", partitioning="hive").to_table()
    assert t.column("sim_status").null_count == 0

"""End to end over HTTP: a real uvicorn controller subprocess on the two-node loopback Ray cluster.

Upload a mesh, submit a coarse-grid job, poll until done, read the dataset back (pyarrow,
DuckDB, pandas): rows equal the grid's feasible count exactly, ids unique, every checksum
matches the manifest; plus idempotent submission and cancel.
"""

from __future__ import annotations

import hashlib
import time

import duckdb
import pandas as pd
import pyarrow.dataset as ds
import pytest
import trimesh

from graspgrid.geometry.grid import GridPlan, GridSpec
from graspgrid.objects.catalog import resolve_object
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
    body = {
        "object_id": object_id,
        "grid": {"step": TINY["step"], "so3_level": TINY["so3_level"]},
        "chunk_size": TINY["chunk_size"],
        "simulate": False,
    }  # filter only, unless a test asks to simulate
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
    r = api.post("/v1/jobs", json=_job_body(object_id, chunk_size=1024))  # 15 chunks: both nodes, pages, every file checked
    assert r.status_code == 201, r.text
    job_id = r.json()["job_id"]
    j, seen = _poll(api, job_id)
    assert j["state"] == "succeeded", j
    assert seen == sorted(seen)  # progress never goes backwards
    want = expected_feasible()
    assert j["rows"] == j["poses"]["feasible"] == want
    plan = GridPlan.build(resolve_object("builtin:box").bounds, GridSpec(**{**TINY, "chunk_size": 1024}))
    n = plan.num_chunks
    assert j["chunks"] == {"total": n, "done": n, "failed": 0} and j["poses"]["enumerated"] == plan.total
    assert j["throughput"] > 0 and j["eta_s"] is None

    m = api.get(f"/v1/jobs/{job_id}/results").json()
    assert m["rows"] == want and m["chunks_committed"] == n and len(m["chunks"]) == n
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
    page = api.get(f"/v1/jobs/{job_id}/results", params={"limit": 3, "offset": 10}).json()
    assert [c["chunk"] for c in page["chunks"]] == list(range(10, 13)) and page["rows"] == want
    listed = api.get("/v1/jobs", params={"state": "succeeded"}).json()["jobs"]
    assert job_id in {x["job_id"] for x in listed}
    stored = (controller.tmp / "store" / "jobs" / job_id / "manifest.json").read_text()
    assert f'"rows": {want}' in stored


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


@pytest.fixture(scope="module")
def simulated_job(api, object_id):
    """A finished filter + MuJoCo job of the box (3 chunks, 548 grasps simulated), the reference of the evaluation tests."""
    from graspgrid.simulation.spec import SimulationSpec

    grid = {"step": 0.03, "so3_level": 0}
    body = _job_body(object_id, grid=grid, chunk_size=2048, simulate=True, simulation=SimulationSpec().to_dict())
    r = api.post("/v1/jobs", json=body)
    assert r.status_code == 201, r.text
    j, _ = _poll(api, r.json()["job_id"], timeout=300)
    return j


def test_simulation_job(controller, simulated_job):
    j = simulated_job
    assert j["state"] == "succeeded", j
    assert j["poses"]["simulated"] == j["poses"]["feasible"] == j["rows"] > 0
    assert 0 <= j["poses"]["succeeded"] <= j["poses"]["simulated"]
    root = controller.tmp / "store" / "jobs" / j["job_id"] / "dataset"
    t = ds.dataset(root, format="parquet", partitioning="hive").to_table()
    assert t.column("sim_status").null_count == 0


def _poll_eval(api, eid, timeout=300):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        e = api.get(f"/v1/evaluations/{eid}").json()
        if e["state"] not in ("queued", "running"):
            return e
        time.sleep(0.2)
    raise TimeoutError(eid)


def test_evaluation_over_http(api, simulated_job):
    """POST /v1/evaluations against the simulated reference: status, curves, plot, missed grasps, samples."""
    ref = simulated_job["job_id"]
    body = {
        "reference_job_id": ref,
        "sampler": "approach",
        "params": {"alpha": 0, "beta": "0"},
        "n": 400,
        "chunk_samples": 150,
        "seed": 7,
        "eps": [0.2, 0.4],
        "robust": {"eps": 0.5, "gamma": 0.05},
        "missed_k": 4,
    }
    r = api.post("/v1/evaluations", json=body, headers={"Idempotency-Key": "eval-1"})
    assert r.status_code == 201, r.text
    eid = r.json()["evaluation_id"]
    assert r.json()["chunks"]["total"] == 4 and r.json()["params"] == {"alpha": 0.0, "beta": 0.0, "qmc": "none"}
    stored = r.json()["spec"]  # the EvaluationJobSpec of the job: the evaluation spec, canonical, simulate resolved
    assert stored["version"] == 2 and stored["reference_job_id"] == ref
    assert stored["evaluation"]["simulate"] is True and stored["evaluation"]["gripper"] == "franka_panda"
    again = api.post("/v1/evaluations", json=body, headers={"Idempotency-Key": "eval-1"})
    assert again.status_code == 200 and again.json()["evaluation_id"] == eid
    e = _poll_eval(api, eid)
    assert e["state"] == "succeeded", e
    assert e["samples"]["drawn"] == e["samples"]["simulated"] == 400 and e["samples"]["candidates"] >= 400
    assert 0 <= e["samples"]["succeeded"] <= 400 and e["cpu_seconds"] > 0
    res = e["result"]
    assert res["samples"] == 400 and res["references"] == simulated_job["poses"]["succeeded"]
    assert res["precision"] == pytest.approx(e["samples"]["succeeded"] / 400)
    assert 0 <= res["cov1"]["0.2"] <= res["cov1"]["0.4"] <= 1

    curves = api.get(e["links"]["curves"])
    assert curves.status_code == 200 and curves.headers["content-type"].startswith("application/json")
    c = curves.json()
    assert c["coverage"]["0.4"][-1] == res["cov1"]["0.4"] and c["checkpoints"][-1] == 400
    assert len(c["cpu_seconds"]) == len(c["checkpoints"]) and len(c["missed"]) == 4
    png = api.get(e["links"]["plot"])
    assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"
    missed = api.get(e["links"]["missed"])
    assert missed.status_code == 200 and missed.headers["content-type"] == "application/vnd.apache.parquet"
    got = 0
    for k in range(3):
        s = api.get(f"/v1/evaluations/{eid}/samples/{k}")
        assert s.status_code == 200
        import io

        import pyarrow.parquet as pq

        got += pq.read_table(io.BytesIO(s.content)).num_rows
    assert got == 400
    assert api.get(f"/v1/evaluations/{eid}/samples/3").status_code == 404  # the final chunk is not a sample chunk
    assert eid in {x["evaluation_id"] for x in api.get("/v1/evaluations").json()["evaluations"]}
    assert eid not in {x["job_id"] for x in api.get("/v1/jobs").json()["jobs"]}
    assert api.get(f"/v1/jobs/{eid}").status_code == 404


def test_evaluation_bad_requests(api, object_id, simulated_job):
    ref = simulated_job["job_id"]
    base = {"reference_job_id": ref, "sampler": "uniform", "n": 10}
    unknown = api.post("/v1/evaluations", json={**base, "reference_job_id": "f" * 32})
    assert unknown.status_code == 404 and "unknown reference job" in unknown.json()["detail"]
    bad_param = api.post("/v1/evaluations", json={**base, "sampler": "antipodal", "params": {"alpha": 3}})
    assert bad_param.status_code == 422 and "alpha" in bad_param.json()["detail"]
    assert api.post("/v1/evaluations", json={**base, "sampler": "gaussian"}).status_code == 422
    assert api.post("/v1/evaluations", json={**base, "n": 0}).status_code == 422
    assert api.post("/v1/evaluations", json={**base, "eps": [-1]}).status_code == 422
    gripper = api.post("/v1/evaluations", json={**base, "gripper": "no_such_gripper"})  # the EvaluationSpec's check
    assert gripper.status_code == 422 and "unknown gripper 'no_such_gripper'" in gripper.json()["detail"]
    path = api.post("/v1/evaluations", json={**base, "gripper": "/etc/grippers/x.yaml"})  # names only, no paths
    assert path.status_code == 422
    robust = api.post("/v1/evaluations", json={**base, "robust": {"eps": 10}})  # the model allows 10, the spec not
    assert robust.status_code == 422 and "robust.eps must be in [0, 10)" in robust.json()["detail"]
    running = api.post("/v1/jobs", json=_job_body(object_id, chunk_size=8)).json()["job_id"]
    try:
        r = api.post("/v1/evaluations", json={**base, "reference_job_id": running})
        assert r.status_code == 409 and "still" in r.json()["detail"]
    finally:
        api.post(f"/v1/jobs/{running}/cancel")
    assert api.get(f"/v1/evaluations/{ref}").status_code == 404  # a grid job is not an evaluation
    assert api.get("/v1/evaluations/" + "0" * 32 + "/curves").status_code == 404

"""graspgrid.client against a live uvicorn controller on the loopback Ray cluster: every typed method on one small
filter job of the built-in box (3 cm / L = 0), its results downloaded and checked, exports read back through
graspgrid.io.grasp_formats, a small evaluation, and the API's 4xx reasons raised as the client's exceptions.

The default selection runs one test (upload, submit, wait, download, a typed 4xx: the controller and the one job
are built only for it); the rest are ``slow`` (``-m slow``) and share the same module fixtures."""

from __future__ import annotations

import hashlib
import io

import numpy as np
import pyarrow.dataset as ds
import pytest
import trimesh

from graspgrid.client import (
    ApiError,
    Benchmark,
    Client,
    Conflict,
    Evaluation,
    GraspSetInfo,
    Job,
    JobFailed,
    NotFound,
    ObjectInfo,
    TooLarge,
    Unauthorized,
    Unprocessable,
)
from graspgrid.grippers.builtins import builtin_gripper
from graspgrid.io.grasp_formats import GraspSet, read_grasp_set, write_grasp_set
from graspgrid.simulation.spec import SimulationSpec
from tests.gripper_files import boxes_yaml
from tests.ray_helpers import TOKEN, ControllerProcess

pytestmark = pytest.mark.cluster
MAX_BODY = 2 << 20
GRID = {"step": 0.03, "so3_level": 0}


@pytest.fixture(scope="module")
def controller(ray_cluster, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ctl")
    c = ControllerProcess(tmp, ray_cluster.address, extra_env={"GRASPGRID_MAX_BODY_BYTES": str(MAX_BODY)}).start()
    yield c
    c.stop()


@pytest.fixture(scope="module")
def client(controller):
    with Client(controller.url, token=TOKEN) as c:
        yield c


def _box_ply() -> bytes:
    return trimesh.exchange.ply.export_ply(trimesh.creation.box(extents=(0.05, 0.05, 0.10)), encoding="binary")


@pytest.fixture(scope="module")
def obj(client) -> ObjectInfo:
    return client.upload_object(_box_ply(), "ply", name="box")


@pytest.fixture(scope="module")
def job(client, obj) -> Job:
    """The one job: a filter-only 3 cm / L = 0 grid of the box, waited for with the plain progress lines."""
    j = client.submit_job(obj.object_id, **GRID, chunk_size=2048, simulate=False, idempotency_key="client-job")
    assert isinstance(j, Job) and j.state in ("queued", "running") and j.progress[1] == j.chunks["total"] > 1
    again = client.submit_job(obj.object_id, **GRID, chunk_size=2048, simulate=False, idempotency_key="client-job")
    assert again.job_id == j.job_id
    return client.wait(j.job_id, timeout=180, poll=0.2)


def test_upload_submit_wait_download_and_a_typed_error(client, obj, job, tmp_path):
    """The default selection's client test: the object uploaded, the job submitted (once for two calls with one
    Idempotency-Key) and waited for, its chunks downloaded against the manifest, and a 404 raised as NotFound."""
    assert len(obj.object_id) == 16 and obj.name == "box" and obj.volume == pytest.approx(0.05 * 0.05 * 0.10, rel=1e-6)
    assert isinstance(job, Job) and job.state == "succeeded" and job.rows == job.poses["feasible"] > 0
    m = client.results(job.job_id)
    files = client.download_results(job.job_id, tmp_path / "results")
    assert len(files) == len(m.chunks) == job.chunks["total"]
    by_chunk = {c["chunk"]: c["sha256"] for c in m.chunks}
    assert all(hashlib.sha256(f.read_bytes()).hexdigest() == by_chunk[int(f.stem.split("-")[1])] for f in files)
    assert ds.dataset(tmp_path / "results", format="parquet").count_rows() == job.rows
    with pytest.raises(NotFound) as e:
        client.get_job("0" * 32)
    assert isinstance(e.value, ApiError) and e.value.status == 404 and "unknown job" in e.value.reason


@pytest.mark.slow
def test_objects_and_grippers(client, obj, tmp_path):
    assert len(obj.object_id) == 16 and obj.name == "box" and obj.volume == pytest.approx(0.05 * 0.05 * 0.10, rel=1e-6)
    path = tmp_path / "box.ply"
    path.write_bytes(_box_ply())
    assert client.upload_object(path).object_id == obj.object_id  # a path: format from its suffix, same content hash
    assert client.get_object(obj.object_id).bounds == obj.bounds
    assert obj.object_id in {o.object_id for o in client.list_objects()}
    stl = trimesh.load(io.BytesIO(client.object_mesh(obj.object_id, "stl")), file_type="stl")
    assert stl.volume == pytest.approx(obj.volume, rel=1e-6)
    assert len(client.object_mesh(obj.object_id)["vertices"]) == 3 * len(stl.vertices)
    names = {g.id for g in client.list_grippers()}
    assert {"franka_panda", "robotiq_2f85"} <= names
    panda = client.get_gripper("franka_panda")
    assert panda.source == "builtin" and panda.default and panda.max_opening == pytest.approx(builtin_gripper("franka_panda").max_opening)
    up = client.upload_gripper(boxes_yaml("client_boxes").encode())
    assert up.source == "uploaded" and up.id == up.content_hash and up.name == "client_boxes" and up.num_parts == 3
    assert client.upload_gripper(boxes_yaml("client_boxes").encode(), meshes={}).id == up.id


@pytest.mark.slow
def test_job_waited_with_progress(client, obj, job, capfd):
    assert job.state == "succeeded" and job.finished
    assert job.rows == job.poses["feasible"] > 0 and job.progress == (job.chunks["total"],) * 2
    plan = client.plan(obj.object_id, **GRID, chunk_size=2048, simulate=False)
    assert (plan.poses, plan.chunks, plan.grid_hash) == (job.poses["total"], job.chunks["total"], job.grid_hash)
    assert job.job_id in {j.job_id for j in client.list_jobs(state="succeeded")}
    assert client.default_simulation() == SimulationSpec().to_dict()
    shown = client.job_grasps(job.job_id, limit=10, successes_only=False)
    assert shown["total"] == job.rows and shown["shown"] == 10 and shown["counts"]["unsimulated"] == job.rows
    # a second wait on a finished job prints its final line and returns at once
    capfd.readouterr()
    assert client.wait(job, progress=True).job_id == job.job_id
    assert f"succeeded, {job.chunks['total']}/{job.chunks['total']} chunks" in capfd.readouterr().err


@pytest.mark.slow
def test_download_results(client, job, tmp_path):
    m = client.results(job.job_id)
    assert m.chunks_committed == job.chunks["total"] == len(m.chunks) and m.rows == job.rows
    files = client.download_results(job.job_id, tmp_path / "results")
    assert len(files) == len(m.chunks)
    by_chunk = {c["chunk"]: c["sha256"] for c in m.chunks}
    for f in files:
        assert hashlib.sha256(f.read_bytes()).hexdigest() == by_chunk[int(f.stem.split("-")[1])]
    t = ds.dataset(tmp_path / "results", format="parquet").to_table()
    ids = t.column("grasp_id").to_numpy()
    assert t.num_rows == job.rows and len(np.unique(ids)) == len(ids)
    assert client.download_chunk(job.job_id, 0) == files[0].read_bytes()


@pytest.mark.slow
def test_exports_read_back_as_grasp_sets(client, job, tmp_path):
    panda = builtin_gripper("franka_panda")
    for fmt in ("acronym", "npz"):
        data = client.export(job.job_id, fmt, include_unsimulated=True)
        gs = read_grasp_set(data, gripper=panda)
        assert len(gs) == job.rows, fmt
    out = client.export(job.job_id, "npz", tmp_path / "x.npz", include_unsimulated=True, max=5, seed=1)
    assert len(read_grasp_set(out.read_bytes(), gripper=panda)) == 5


@pytest.mark.slow
def test_evaluation(client, job):
    e = client.submit_evaluation(job.job_id, "uniform", 60, chunk_samples=30, seed=3, simulate=False, eps=[0.3])
    assert isinstance(e, Evaluation) and e.reference_job_id == job.job_id
    done = client.wait(e.evaluation_id, timeout=180, poll=0.2, progress=False)
    assert isinstance(done, Evaluation) and done.state == "succeeded"
    assert done.result["samples"] == 60 and 0 <= done.result["cov1"]["0.3"] <= 1
    curves = client.evaluation_curves(done.evaluation_id)
    assert curves["coverage"]["0.3"][-1] == done.result["cov1"]["0.3"]
    assert client.evaluation_file(done.evaluation_id, "plot")[:8] == b"\x89PNG\r\n\x1a\n"
    assert done.evaluation_id in {x.evaluation_id for x in client.list_evaluations()}
    assert client.evaluation_grasps(done.evaluation_id, which="samples")["total"] == 60


@pytest.mark.slow
def test_api_errors_are_typed(client, controller, obj, job):
    with pytest.raises(NotFound) as e:
        client.get_job("0" * 32)
    assert e.value.status == 404 and "unknown job" in e.value.reason
    with pytest.raises(Unprocessable) as e:
        client.submit_job(obj.object_id, step=10.0, so3_level=0, simulate=False)
    assert e.value.status == 422 and "grid.step" in e.value.reason
    with pytest.raises(Unprocessable, match="empty"):
        client.upload_object(b"", "ply")
    with pytest.raises(TooLarge) as e:
        client.upload_object(b"x" * (MAX_BODY + 1), "ply")
    assert e.value.status == 413
    with pytest.raises(Conflict, match="already"):
        client.cancel_job(job.job_id)
    with pytest.raises(Conflict):  # the key names another request
        client.submit_job(obj.object_id, step=0.05, so3_level=0, simulate=False, idempotency_key="client-job")
    with Client(controller.url, token="wrong") as bad, pytest.raises(Unauthorized) as e:
        bad.list_jobs()
    assert isinstance(e.value, ApiError) and e.value.status == 401
    with pytest.raises(Unprocessable, match="not simulated"):
        client.select_grasps(job.job_id, 0.1)
    with pytest.raises(ValueError, match="format"):
        client.upload_object(b"ply", None)


@pytest.mark.slow
def test_a_cancelled_job_raises_job_failed(client, obj):
    j = client.submit_job(obj.object_id, step=0.02, so3_level=1, chunk_size=1 << 15, simulate=False)
    client.cancel_job(j.job_id)
    with pytest.raises(JobFailed) as e:
        client.wait(j.job_id, timeout=120, poll=0.2, progress=False)
    assert e.value.job.state == "cancelled"
    assert client.wait(j.job_id, progress=False, raise_on_failure=False).state == "cancelled"


@pytest.mark.slow
def test_grasp_set_upload_and_score(client, job):
    """POST /v1/grasp-sets (raw body; multipart with a camera) and /v1/benchmarks: a set of the job's own poses."""
    panda = builtin_gripper("franka_panda")
    poses = read_grasp_set(client.export(job.job_id, "npz", include_unsimulated=True, max=40), gripper=panda).poses
    data = write_grasp_set(GraspSet(poses, np.linspace(1, 0, len(poses)), "", ""), "graspnet", gripper=panda)
    gs = client.upload_grasp_set(data, name="client-set")
    assert isinstance(gs, GraspSetInfo) and (gs.grasps, gs.format, gs.has_scores, gs.name) == (40, "graspnet", True, "client-set")
    assert client.get_grasp_set(gs.id).grasps == 40 and gs.id in {g.id for g in client.list_grasp_sets()}
    camera = np.eye(4)
    camera[:3, 3] = [0.1, 0.2, 0.5]
    cgn = write_grasp_set(GraspSet(poses, np.ones(len(poses)), "", ""), "contact_graspnet", gripper=panda, camera_to_object=camera)
    same = client.upload_grasp_set(cgn, "contact_graspnet", name="cgn", camera_to_object=camera)  # multipart
    assert same.format == "contact_graspnet" and same.grasps == 40
    bad = bytearray(write_grasp_set(GraspSet(poses, None, "", ""), "npy", gripper=panda))
    bad[-8:] = np.float64(np.nan).tobytes()  # the last row's [3,3]
    with pytest.raises(Unprocessable, match="row 39") as e:
        client.upload_grasp_set(bytes(bad), "npy")
    assert (e.value.field, e.value.row) == ("poses", 39)

    b = client.score(job.job_id, gs.id, eps=[0.3])
    assert isinstance(b, Benchmark) and len(b.id) == 32 and b.reference_job_id == job.job_id and b.grasp_set == gs.id
    assert isinstance(client.status(b.id), Benchmark)
    done = client.wait(b.id, timeout=240, poll=0.5, progress=False)
    assert isinstance(done, Benchmark) and done.state == "succeeded" and done.grasps["total"] == 40
    assert done.grasps["checked"] == 40 and done.grasps["feasible"] == 40  # the reference's own feasible poses
    score = client.benchmark_score(b.id)
    assert isinstance(score, dict) and score
    assert b.id in {x.id for x in client.list_benchmarks(reference_job=job.job_id)}

"""The scheduler on a real two-node Ray cluster (loopback): exact results, failures, resume, cancel, S3."""

from __future__ import annotations

import hashlib
import time

import pytest

from graspgrid.geometry.grid import GridPlan, GridSpec
from graspgrid.io.results_store import ResultsStore
from graspgrid.job_spec import GridJobSpec
from graspgrid.objects.catalog import resolve_object
from scheduler.dispatch import Scheduler
from scheduler.jobs import register_object, submit_job
from scheduler.ledger import Ledger
from tests.ray_helpers import TINY, MotoServer, expected_feasible

pytestmark = pytest.mark.cluster


@pytest.fixture(scope="module")
def feasible():
    return expected_feasible()


@pytest.fixture(scope="module")
def box():
    return resolve_object("builtin:box")


def _setup(tmp_path, box, uri=None, **grid):
    ledger = Ledger(str(tmp_path / "ledger.sqlite"))
    store = ResultsStore(uri or tmp_path / "store")
    register_object(ledger, store, box)
    job, _ = submit_job(ledger, GridJobSpec(box.object_id, GridSpec(**{**TINY, **grid})))
    return ledger, store, job


def _check_results(ledger, store, job_id, expected_rows):
    t = store.dataset(job_id).to_table()
    ids = t.column("grasp_id").to_pylist()
    assert len(ids) == expected_rows and len(set(ids)) == expected_rows
    m = store.read_manifest(job_id)
    assert m["rows"] == expected_rows and m["chunks_committed"] == m["num_chunks"]
    assert sorted(c["relpath"] for c in m["chunks"]) == store.list_chunk_files(job_id)
    for c in m["chunks"]:
        assert hashlib.sha256(store.read_chunk_bytes(job_id, c["relpath"])).hexdigest() == c["sha256"]
    return m


def test_job_end_to_end_exact(ray_cluster, tmp_path, box, feasible):
    ledger, store, job = _setup(tmp_path, box)
    sched = Scheduler(ledger, store, max_in_flight=3).start()
    try:
        j = sched.wait_job(job.job_id, timeout=180)
    finally:
        sched.stop()
    plan = GridPlan.build(box.bounds, GridSpec(**TINY))
    assert j.state == "succeeded" and j.chunks_done == plan.num_chunks and j.rows == feasible
    assert j.poses_done == j.total_poses == plan.total
    m = _check_results(ledger, store, job.job_id, feasible)
    assert sched.max_in_flight_seen <= 3
    assert all(c["attempt"] == 1 for c in m["chunks"])
    pids = {c["pid"] for c in ledger.committed(job.job_id)}
    assert len(pids) >= 2  # both nodes' workers took chunks


def test_deterministic_error_fails_chunks_with_reason_not_retried(ray_cluster, tmp_path, box):
    ledger, store, job = _setup(tmp_path, box, chunk_size=4096)  # 4 chunks
    store.fs.delete_file(store.path("objects", box.object_id + ".ply"))  # workers cannot load the object
    sched = Scheduler(ledger, store, max_in_flight=2, max_retries=3).start()
    try:
        j = sched.wait_job(job.job_id, timeout=120)
    finally:
        sched.stop()
    assert j.state == "failed" and j.chunks_failed == 4 and j.chunks_done == 0
    errs = ledger.job_errors(job.job_id)
    assert len(errs) == 4 and all("ChunkFileError" in e.error and "not in the results store" in e.error for e in errs)
    for k in range(4):  # not retried: one attempt each (Ray retries only RetryableError)
        assert store.mark_attempt(job.job_id, k) == 2
        assert ledger.chunk(job.job_id, k).submissions == ledger.chunk(job.job_id, k).attempts == 1


def test_resume_after_restart_skips_committed_and_reruns_uncommitted(ray_cluster, tmp_path, box, feasible):
    from workers.chunk_task import run_chunk

    ledger, store, job = _setup(tmp_path, box)
    jid, spec = job.job_id, job.spec
    last = job.num_chunks - 1
    # "after the rename, before the ledger commit": the last chunk's file exists, the ledger never heard of it
    run_chunk(store.uri, jid, {**spec, "simulation": None, "include_rejected": False}, last)
    sched = Scheduler(ledger, store, max_in_flight=2).start()
    while ledger.get_job(jid).chunks_done < 15:
        time.sleep(0.05)
    sched.stop()
    before = {m["chunk"] for m in ledger.committed(jid)}
    assert 15 <= len(before) < job.num_chunks
    ledger2 = Ledger(ledger.path)  # a new controller on the same ledger
    sched2 = Scheduler(ledger2, store, max_in_flight=2).start()
    try:
        j = sched2.wait_job(jid, timeout=180)
    finally:
        sched2.stop()
    assert j.state == "succeeded" and j.rows == feasible
    m = _check_results(ledger2, store, jid, feasible)
    attempts = {c["chunk"]: c["attempt"] for c in m["chunks"]}
    assert all(attempts[k] == 1 for k in before)  # committed chunks were not redone
    assert attempts[last] == 2  # the orphan file was replaced by a rerun, not duplicated


def test_cancel_stops_dispatch_and_in_flight(ray_cluster, tmp_path, box):
    ledger, store, job = _setup(tmp_path, box, chunk_size=16)  # ~960 chunks
    sched = Scheduler(ledger, store, max_in_flight=2).start()
    try:
        while ledger.get_job(job.job_id).chunks_done < 3:
            time.sleep(0.05)
        ledger.request_cancel(job.job_id)
        sched.wake()
        time.sleep(1.0)
        assert sched.in_flight == 0
        done = ledger.get_job(job.job_id).chunks_done
        time.sleep(1.0)
        j = ledger.get_job(job.job_id)
        assert j.state == "cancelled" and j.chunks_done == done < j.num_chunks
    finally:
        sched.stop()


def test_s3_store_through_the_cluster(ray_cluster, tmp_path, box, feasible):
    moto = MotoServer(tmp_path)
    try:
        moto.make_bucket("gg-jobs")
        ledger, store, job = _setup(tmp_path, box, uri=moto.uri("gg-jobs"))
        sched = Scheduler(ledger, store, max_in_flight=2).start()
        try:
            j = sched.wait_job(job.job_id, timeout=180)
        finally:
            sched.stop()
        assert j.state == "succeeded" and j.rows == feasible
        _check_results(ledger, store, job.job_id, feasible)
    finally:
        moto.stop()


@pytest.mark.parametrize(
    "point",
    [
        pytest.param("before_write", marks=pytest.mark.chaos),  # each ~15 s (fresh runtime-env workers):
        pytest.param("mid_write", marks=pytest.mark.chaos),  # the default suite keeps one; the store-level
        pytest.param("before_rename", marks=pytest.mark.chaos),  # tests cover all four points by default
        "after_rename",
    ],
)
def test_worker_crash_at_each_write_point_during_a_job(ray_cluster, tmp_path, box, point):
    """A Ray worker dies (os._exit) at a point of writing chunk 2: Ray retries it; no torn, lost or extra file."""
    ledger, store, job = _setup(tmp_path, box, chunk_size=2048)  # 8 chunks
    env = {"GRASPGRID_FAULT_POINT": point, "GRASPGRID_FAULT_CHUNK": "2", "GRASPGRID_FAULT_ONCE": str(tmp_path / "fired")}
    sched = Scheduler(ledger, store, max_in_flight=2, task_options={"runtime_env": {"env_vars": env}}).start()
    try:
        j = sched.wait_job(job.job_id, timeout=180)
    finally:
        sched.stop()
    assert (tmp_path / "fired").exists()  # the fault really fired in a worker
    assert j.state == "succeeded" and j.chunks_failed == 0
    want = expected_feasible(dict(TINY, chunk_size=2048))
    _check_results(ledger, store, job.job_id, want)
    c2 = ledger.chunk(job.job_id, 2)
    assert c2.attempts == 2 and c2.submissions == 1  # Ray's retry, recorded
    store.sweep_temporaries(job.job_id)

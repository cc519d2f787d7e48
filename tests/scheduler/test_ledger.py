"""The SQLite ledger: claiming is bounded and lazy, commits count once, recovery, cancel, idempotency."""

from __future__ import annotations

import pytest

from graspgrid.grid import GridSpec
from scheduler.jobs import IdempotencyConflictError, UnknownObjectError, submit_job
from scheduler.ledger import Ledger

OID = "00112233445566aa"


def _manifest(k, rows=2, poses=10):
    return {"chunk": k, "relpath": f"r/{k}", "sha256": "0" * 64, "bytes": 1, "rows": rows, "poses": poses,
            "counts": {"feasible": rows, "empty": 3, "collision": poses - rows - 3}, "attempt": 1}


@pytest.fixture
def ledger(tmp_path):
    led = Ledger(str(tmp_path / "l.sqlite"))
    led.add_object(OID, "box", [[-0.025, -0.025, -0.05], [0.025, 0.025, 0.05]], 2.5e-4, False)
    yield led
    led.close()


def _job(ledger, n=5, **kw):
    return ledger.create_job(object_id=OID, spec={"object_id": OID}, grid_hash="g", num_chunks=n,
                             total_poses=10 * n, **kw)[0]


def test_claim_is_bounded_and_lazy(ledger):
    j = _job(ledger, n=1000)
    got = ledger.claim(3)
    assert [k for _, k, _ in got] == [0, 1, 2]
    assert ledger.get_job(j["job_id"])["state"] == "running"
    assert ledger.get_job(j["job_id"])["next_chunk"] == 3
    n_rows = ledger._db.execute("SELECT count(*) FROM chunks").fetchone()[0]
    assert n_rows == 3  # rows only for dispatched chunks, not the job's 1000


def test_commit_counts_once_and_finishes(ledger):
    j = _job(ledger, n=2)
    ledger.claim(2)
    assert ledger.commit_chunk(j["job_id"], 0, _manifest(0))
    assert not ledger.commit_chunk(j["job_id"], 0, _manifest(0))  # at-least-once: second delivery ignored
    assert ledger.get_job(j["job_id"])["chunks_done"] == 1
    assert ledger.commit_chunk(j["job_id"], 1, _manifest(1))
    job = ledger.get_job(j["job_id"])
    assert (job["state"], job["chunks_done"], job["rows"], job["poses_done"], job["feasible"]) == ("succeeded", 2, 4, 20, 4)
    assert [m["chunk"] for m in ledger.committed(j["job_id"])] == [0, 1]


def test_failures_retry_then_fail_with_reason(ledger):
    j = _job(ledger, n=2)
    ledger.claim(2)
    assert ledger.fail_chunk(j["job_id"], 0, "StoreUnavailableError: x", retry=True, max_submissions=2) == "pending"
    assert [k for _, k, _ in ledger.claim(5)] == [0]
    assert ledger.fail_chunk(j["job_id"], 0, "StoreUnavailableError: x", retry=True, max_submissions=2) == "failed"
    assert ledger.fail_chunk(j["job_id"], 1, "MeshError: bad", retry=False, max_submissions=9) == "failed"
    job = ledger.get_job(j["job_id"])
    assert job["state"] == "failed" and job["chunks_failed"] == 2 and "2 of 2" in job["error"]
    assert {e["error"] for e in ledger.job_errors(j["job_id"])} == {"StoreUnavailableError: x", "MeshError: bad"}


def test_recover_requeues_in_flight_only(tmp_path, ledger):
    j = _job(ledger, n=4)
    ledger.claim(3)
    ledger.commit_chunk(j["job_id"], 0, _manifest(0))
    led2 = Ledger(ledger.path)  # a restarted controller
    assert led2.recover() == 2
    assert [k for _, k, _ in led2.claim(10)] == [1, 2, 3]
    assert led2.get_job(j["job_id"])["chunks_done"] == 1


def test_cancel_stops_claims(ledger):
    j = _job(ledger, n=10)
    ledger.claim(2)
    assert ledger.request_cancel(j["job_id"])["state"] == "cancelled"
    assert ledger.claim(10) == []


def test_submit_job_idempotency_and_unknown_object(ledger):
    spec = GridSpec(step=0.02, so3_level=0, chunk_size=256)
    a, created = submit_job(ledger, OID, spec, idempotency_key="key-1")
    b, created2 = submit_job(ledger, OID, spec, idempotency_key="key-1")
    assert created and not created2 and a["job_id"] == b["job_id"]
    assert a["num_chunks"] == 60 and a["total_poses"] == 15312
    with pytest.raises(IdempotencyConflictError):
        submit_job(ledger, OID, GridSpec(step=0.03, so3_level=0, chunk_size=256), idempotency_key="key-1")
    with pytest.raises(UnknownObjectError):
        submit_job(ledger, "ffffffffffffffff", spec)

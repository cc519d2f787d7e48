"""The SQLite ledger: claiming is bounded and lazy, commits count once, recovery, cancel, idempotency."""

from __future__ import annotations

import dataclasses

import pytest

from graspgrid.geometry.grid import GridPlan, GridSpec
from graspgrid.job_spec import GridJobSpec
from scheduler.jobs import IdempotencyConflictError, UnknownObjectError, submit_job
from scheduler.ledger import Ledger

OID = "00112233445566aa"


def _manifest(k, rows=2, poses=10):
    return {
        "chunk": k,
        "relpath": f"r/{k}",
        "sha256": "0" * 64,
        "bytes": 1,
        "rows": rows,
        "poses": poses,
        "counts": {"feasible": rows, "empty": 3, "collision": poses - rows - 3},
        "attempt": 1,
    }


@pytest.fixture
def ledger(tmp_path):
    led = Ledger(str(tmp_path / "l.sqlite"))
    led.add_object(OID, "box", [[-0.025, -0.025, -0.05], [0.025, 0.025, 0.05]], 2.5e-4, False)
    yield led
    led.close()


def _job(ledger, n=5, **kw):
    return ledger.create_job(object_id=OID, spec={"object_id": OID}, grid_hash="g", num_chunks=n, total_poses=10 * n, **kw)[0]


def test_claim_is_bounded_and_lazy(ledger):
    j = _job(ledger, n=1000)
    got = ledger.claim(3)
    assert [k for _, k, _ in got] == [0, 1, 2]
    assert ledger.get_job(j.job_id).state == "running"
    assert ledger.get_job(j.job_id).next_chunk == 3
    n_rows = ledger._db.execute("SELECT count(*) FROM chunks").fetchone()[0]
    assert n_rows == 3  # rows only for dispatched chunks, not the job's 1000


def test_commit_counts_once_and_finishes(ledger):
    j = _job(ledger, n=2)
    ledger.claim(2)
    assert ledger.commit_chunk(j.job_id, 0, _manifest(0))
    assert not ledger.commit_chunk(j.job_id, 0, _manifest(0))  # at-least-once: second delivery ignored
    assert ledger.get_job(j.job_id).chunks_done == 1
    assert ledger.commit_chunk(j.job_id, 1, _manifest(1))
    job = ledger.get_job(j.job_id)
    assert (job.state, job.chunks_done, job.rows, job.poses_done, job.feasible) == ("succeeded", 2, 4, 20, 4)
    assert [m["chunk"] for m in ledger.committed(j.job_id)] == [0, 1]


def test_failures_retry_then_fail_with_reason(ledger):
    j = _job(ledger, n=2)
    ledger.claim(2)
    assert ledger.fail_chunk(j.job_id, 0, "StoreUnavailableError: x", retry=True, max_submissions=2) == "pending"
    assert [k for _, k, _ in ledger.claim(5)] == [0]
    assert ledger.fail_chunk(j.job_id, 0, "StoreUnavailableError: x", retry=True, max_submissions=2) == "failed"
    assert ledger.fail_chunk(j.job_id, 1, "MeshError: bad", retry=False, max_submissions=9) == "failed"
    job = ledger.get_job(j.job_id)
    assert job.state == "failed" and job.chunks_failed == 2 and "2 of 2" in job.error
    assert {e.error for e in ledger.job_errors(j.job_id)} == {"StoreUnavailableError: x", "MeshError: bad"}


def test_recover_requeues_in_flight_only(tmp_path, ledger):
    j = _job(ledger, n=4)
    ledger.claim(3)
    ledger.commit_chunk(j.job_id, 0, _manifest(0))
    led2 = Ledger(ledger.path)  # a restarted controller
    assert led2.recover() == 2
    assert [k for _, k, _ in led2.claim(10)] == [1, 2, 3]
    assert led2.get_job(j.job_id).chunks_done == 1


def test_cancel_stops_claims(ledger):
    j = _job(ledger, n=10)
    ledger.claim(2)
    assert ledger.request_cancel(j.job_id).state == "cancelled"
    assert ledger.claim(10) == []


def test_submit_job_idempotency_and_unknown_object(ledger):
    grid = GridSpec(step=0.02, so3_level=0, chunk_size=256)
    spec = GridJobSpec(OID, grid)
    a, created = submit_job(ledger, spec, idempotency_key="key-1")
    b, created2 = submit_job(ledger, spec, idempotency_key="key-1")
    assert created and not created2 and a.job_id == b.job_id
    plan = GridPlan.build(ledger.get_object(OID)["bounds"], grid)  # the grid's own counts: tests/graspgrid
    assert a.total_poses == plan.total > 0 and a.num_chunks == plan.num_chunks == -(-plan.total // 256)
    with pytest.raises(IdempotencyConflictError):
        submit_job(ledger, GridJobSpec(OID, GridSpec(step=0.03, so3_level=0, chunk_size=256)), idempotency_key="key-1")
    with pytest.raises(UnknownObjectError):
        submit_job(ledger, GridJobSpec("ffffffffffffffff", grid))


def test_gated_job_holds_its_last_chunk_until_the_others_commit(ledger):
    j = _job(ledger, n=3, kind="evaluation", gated=True)
    assert [k for _, k, _ in ledger.claim(10)] == [0, 1]  # chunk 2 waits
    ledger.commit_chunk(j.job_id, 0, _manifest(0))
    assert ledger.claim(10) == []
    ledger.commit_chunk(j.job_id, 1, _manifest(1))
    assert [k for _, k, _ in ledger.claim(10)] == [2]
    assert ledger.get_job(j.job_id).state == "running"
    ledger.commit_chunk(j.job_id, 2, _manifest(2))
    done = ledger.get_job(j.job_id)
    assert done.state == "succeeded" and done.kind == "evaluation" and done.gated
    assert [x.job_id for x in ledger.list_jobs(kind="evaluation")] == [j.job_id]
    assert ledger.list_jobs(kind="grid") == []


def test_gated_job_fails_without_running_its_last_chunk(ledger):
    j = _job(ledger, n=3, kind="evaluation", gated=True)
    ledger.claim(10)
    assert ledger.fail_chunk(j.job_id, 0, "SpecError: no feasible poses", retry=False, max_submissions=3) == "failed"
    assert ledger.get_job(j.job_id).state == "running"  # chunk 1 still in flight
    ledger.commit_chunk(j.job_id, 1, _manifest(1))
    failed = ledger.get_job(j.job_id)
    assert failed.state == "failed" and "final chunk did not run" in failed.error
    assert ledger.claim(10) == [] and ledger.chunk(j.job_id, 2) is None


def test_ledger_of_an_older_schema_gains_the_new_columns(tmp_path):
    import sqlite3

    path = tmp_path / "old.sqlite"
    db = sqlite3.connect(path)
    db.executescript("""CREATE TABLE jobs (job_id TEXT PRIMARY KEY, idempotency_key TEXT UNIQUE, request_hash TEXT,
      object_id TEXT NOT NULL, spec TEXT NOT NULL, grid_hash TEXT NOT NULL, num_chunks INTEGER NOT NULL,
      total_poses INTEGER NOT NULL, next_chunk INTEGER NOT NULL DEFAULT 0, state TEXT NOT NULL,
      cancel_requested INTEGER NOT NULL DEFAULT 0, chunks_done INTEGER NOT NULL DEFAULT 0,
      chunks_failed INTEGER NOT NULL DEFAULT 0, poses_done INTEGER NOT NULL DEFAULT 0,
      feasible INTEGER NOT NULL DEFAULT 0, empty INTEGER NOT NULL DEFAULT 0, collision INTEGER NOT NULL DEFAULT 0,
      simulated INTEGER NOT NULL DEFAULT 0, sim_succeeded INTEGER NOT NULL DEFAULT 0, rows INTEGER NOT NULL DEFAULT 0,
      created_at REAL NOT NULL, started_at REAL, finished_at REAL, error TEXT, manifest_at REAL);
      INSERT INTO jobs (job_id, object_id, spec, grid_hash, num_chunks, total_poses, state, created_at)
      VALUES ('a1', 'o', '{}', 'g', 2, 20, 'queued', 1.0);""")
    db.commit()
    db.close()
    led = Ledger(str(path))
    old = led.get_job("a1")
    assert old.kind == "grid" and old.gated is False
    assert [k for _, k, _ in led.claim(5)] == [0, 1]
    led.close()


def test_rows_are_typed_and_read_by_attribute(ledger):
    from scheduler.ledger_rows import ChunkRow, JobRow

    j = _job(ledger, n=2)
    assert isinstance(j, JobRow) and j.state == "queued" and j.kind == "grid"
    assert j.as_dict()["total_poses"] == 20 and j.spec == {"object_id": OID}
    with pytest.raises(dataclasses.FrozenInstanceError):
        j.state = "running"  # frozen
    ledger.claim(1)
    ledger.commit_chunk(j.job_id, 0, _manifest(0))
    c = ledger.chunk(j.job_id, 0)
    assert isinstance(c, ChunkRow) and c.state == "committed" and c.manifest["relpath"] == "r/0" and c.rows == 2


def test_chunk_summaries_of_many_jobs_match_the_per_job_queries(ledger):
    jobs = [_job(ledger, n=3) for _ in range(4)]
    ledger.claim(12)
    a, b = jobs[0].job_id, jobs[1].job_id
    ledger.fail_chunk(a, 1, "StoreUnavailableError: x", retry=True, max_submissions=3)
    ledger.fail_chunk(a, 2, "MeshError: bad", retry=False, max_submissions=3)
    ledger.claim(12)  # chunk 1 of job a again
    ledger.commit_chunk(a, 1, {**_manifest(1), "attempt": 2})
    ledger.fail_chunk(b, 0, "MeshError: worse", retry=False, max_submissions=3)
    ids = [j.job_id for j in jobs] + ["f" * 32]
    many = ledger.chunk_summaries(ids)
    assert set(many) == set(ids)
    for jid in ids:
        assert many[jid].attempts == ledger.attempt_stats(jid)
        assert list(many[jid].errors) == ledger.job_errors(jid)
    assert [e.chunk for e in many[a].errors] == [2]  # chunk 1 committed: its error was cleared
    assert many[a].attempts.as_dict() == {"attempts": 3, "submissions": 4, "max_attempts": 2, "chunks_retried": 1}
    assert many[b].errors[0].error == "MeshError: worse" and many["f" * 32].attempts.attempts == 0
    assert len(ledger.chunk_summaries([b], errors_limit=0)[b].errors) == 0


def test_active_job_limit_counts_queued_and_running(ledger):
    from scheduler.ledger import ActiveJobLimitError

    kw = dict(object_id=OID, spec={}, grid_hash="g", num_chunks=2, total_poses=20, max_active=2)
    first, _ = ledger.create_job(**kw)
    ledger.create_job(**kw)
    with pytest.raises(ActiveJobLimitError, match=r"2 jobs are queued or running.*\(2\)"):
        ledger.create_job(**kw)
    assert ledger.count_active() == 2
    ledger.request_cancel(first.job_id)
    assert ledger.create_job(**kw)[1]


_HOLD_LOCK = """
import sys, time
from scheduler.ledger import Ledger
Ledger(sys.argv[1], owner=True)
print("locked", flush=True)
time.sleep(600)
"""


def _lock_holder(path):
    import subprocess
    import sys

    from tests.ray_helpers import PROJECT_ROOT

    p = subprocess.Popen([sys.executable, "-c", _HOLD_LOCK, str(path)], cwd=PROJECT_ROOT, stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "locked"
    return p


def test_second_owner_is_refused_naming_the_holder_and_readers_are_not(tmp_path):
    import signal

    from graspgrid.errors import DeterministicError, LedgerLockedError

    path = tmp_path / "owned.sqlite"
    holder = _lock_holder(path)
    try:
        with pytest.raises(LedgerLockedError, match=f"pid {holder.pid}") as e:
            Ledger(str(path), owner=True)
        assert isinstance(e.value, DeterministicError)
        reader = Ledger(str(path))  # a reader takes no lock
        assert reader.ping()
        reader.close()
    finally:
        holder.send_signal(signal.SIGKILL)  # by its pid
        holder.wait(10)
    owner = Ledger(str(path), owner=True)  # the kernel released the killed owner's lock
    try:
        assert (tmp_path / "owned.sqlite.lock").read_text().strip() == str(__import__("os").getpid())
        with pytest.raises(LedgerLockedError, match=f"pid {__import__('os').getpid()}"):
            Ledger(str(path), owner=True)  # a second owner in the same process too
    finally:
        owner.close()
    Ledger(str(path), owner=True).close()  # close() released it


def test_reads_do_not_wait_for_a_write_in_progress(ledger):
    import threading

    j = _job(ledger, n=2)
    inside, release, holding = threading.Event(), threading.Event(), []

    def writer():
        with ledger._tx() as db:  # a commit in progress holds the writer's lock
            db.execute("UPDATE jobs SET error='pending write' WHERE job_id=?", (j.job_id,))
            holding.append(True)
            inside.set()
            release.wait(30)
            holding.clear()

    t = threading.Thread(target=writer)
    t.start()
    try:
        assert inside.wait(30)
        seen = ledger.get_job(j.job_id)  # from the read pool: the last commit, not the open transaction
        listed = ledger.list_jobs()
        still_holding = bool(holding)
    finally:
        release.set()
        t.join(30)
    assert still_holding and seen.error is None and [x.job_id for x in listed] == [j.job_id]
    assert ledger.get_job(j.job_id).error == "pending write"

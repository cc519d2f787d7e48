"""The job list answers in a constant number of ledger queries, however many jobs the page holds."""

from __future__ import annotations

from scheduler.ledger import Ledger
from service.routes_jobs import list_jobs

OID = "00112233445566aa"


def _statements_for_page(tmp_path, n_jobs: int) -> tuple[int, int]:
    ledger = Ledger(str(tmp_path / f"l{n_jobs}.sqlite"))
    try:
        ledger.add_object(OID, "box", [[-0.025, -0.025, -0.05], [0.025, 0.025, 0.05]], 2.5e-4, False)
        for _ in range(n_jobs):
            ledger.create_job(object_id=OID, spec={"object_id": OID}, grid_hash="g", num_chunks=4, total_poses=40)
        for job_id, k, _ in ledger.claim(3 * n_jobs):  # running jobs (statuses that are rebuilt on every poll)
            if k == 1:
                ledger.fail_chunk(job_id, k, "StoreUnavailableError: x", retry=True, max_submissions=3)
        ledger.get_job("0" * 32)  # the read pool's connection exists: trace it
        seen: list[str] = []
        for db in [ledger._db, *ledger._reader_list]:
            db.set_trace_callback(seen.append)
        body = list_jobs(ledger, limit=500, offset=0, state=None).body
        return len(seen), body.count(b'"job_id"')
    finally:
        ledger.close()


def test_job_list_queries_do_not_grow_with_the_page(tmp_path):
    few, listed_few = _statements_for_page(tmp_path, 3)
    many, listed_many = _statements_for_page(tmp_path, 40)
    assert (listed_few, listed_many) == (3, 40)
    assert few == many <= 3

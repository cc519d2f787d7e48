"""A sampled job (``submit_job(..., chunk_subset=...)``): only the chosen chunks are claimed and run, the job
finishes when they are committed, its stored spec and hashes are the full job's, and bad subsets are refused."""

from __future__ import annotations

import pytest

from graspgrid.errors import SpecError
from graspgrid.geometry.grid import GridPlan, GridSpec
from graspgrid.io.results_store import ResultsStore
from graspgrid.job_spec import GridJobSpec
from graspgrid.objects.catalog import resolve_object
from scheduler.jobs import IdempotencyConflictError, register_object, submit_job
from scheduler.ledger import Ledger
from tests.ray_helpers import TINY


@pytest.fixture(scope="module")
def box():
    return resolve_object("builtin:box")


@pytest.fixture
def setup(tmp_path, box):
    ledger = Ledger(str(tmp_path / "ledger.sqlite"))
    store = ResultsStore(tmp_path / "store")
    register_object(ledger, store, box)
    yield ledger, store, GridJobSpec(box.object_id, GridSpec(**TINY))
    ledger.close()


def _manifest(k: int, poses: int) -> dict:
    return {
        "chunk": k,
        "relpath": f"r/{k}",
        "sha256": "0" * 64,
        "bytes": 1,
        "rows": 1,
        "poses": poses,
        "counts": {"feasible": 1},
        "attempt": 1,
    }


def test_only_the_subset_is_claimed_and_the_job_finishes_with_it(setup, box):
    ledger, _, spec = setup
    plan = GridPlan.build(box.bounds, spec.grid)
    last = plan.num_chunks - 1  # the short last chunk counts its own poses
    subset = [last, 3, 17]
    job, created = submit_job(ledger, spec, chunk_subset=subset)
    full, _ = submit_job(ledger, spec)
    assert created and job.num_chunks == 3
    sizes = {k: plan.chunk_range(k)[1] - plan.chunk_range(k)[0] for k in subset}
    assert job.total_poses == sum(sizes.values()) < full.total_poses
    assert sizes[last] < spec.grid.chunk_size
    # the stored spec and grid hash are the full job's: a sampled job's chunk files are the full job's files
    assert job.spec == full.spec and job.grid_hash == full.grid_hash
    claimed = ledger.claim(100)
    mine = sorted(k for j, k, _ in claimed if j == job.job_id)
    assert mine == sorted(subset)
    assert ledger.claim(100) == []  # the full job's chunks were all claimed above (100 > its 55); nothing else of the subset
    for k in subset:
        assert ledger.get_job(job.job_id).state == "running"
        ledger.commit_chunk(job.job_id, k, _manifest(k, sizes[k]))
    j = ledger.get_job(job.job_id)
    assert j.state == "succeeded" and j.chunks_done == 3 and j.poses_done == j.total_poses


def test_idempotency_key_covers_the_subset(setup):
    ledger, _, spec = setup
    a, created = submit_job(ledger, spec, chunk_subset=[1, 2], idempotency_key="k")
    b, again = submit_job(ledger, spec, chunk_subset=[2, 1], idempotency_key="k")  # same set, other order
    assert created and not again and a.job_id == b.job_id
    with pytest.raises(IdempotencyConflictError):
        submit_job(ledger, spec, chunk_subset=[1, 3], idempotency_key="k")
    with pytest.raises(IdempotencyConflictError):
        submit_job(ledger, spec, idempotency_key="k")  # the whole grid is another request


@pytest.mark.parametrize("subset", [[], [1, 1], [-1, 2], [0, 10**6], [True, 2], [1.0]])
def test_bad_subsets_are_refused_naming_the_argument(setup, subset):
    ledger, _, spec = setup
    with pytest.raises(SpecError, match="chunk_subset"):
        submit_job(ledger, spec, chunk_subset=subset)
    assert ledger.list_jobs() == []  # nothing was enqueued


@pytest.mark.cluster
def test_a_sampled_job_runs_on_ray_and_writes_exactly_its_chunks(ray_cluster, setup, box, tmp_path):
    from graspgrid.pipeline import ChunkProcessor
    from scheduler.dispatch import Scheduler

    ledger, store, spec = setup
    subset = [5, 40, GridPlan.build(box.bounds, spec.grid).num_chunks - 1]
    job, _ = submit_job(ledger, spec, chunk_subset=subset)
    sched = Scheduler(ledger, store, max_in_flight=2).start()
    try:
        j = sched.wait_job(job.job_id, timeout=180)
    finally:
        sched.stop()
    assert j.state == "succeeded" and sorted(c["chunk"] for c in ledger.committed(job.job_id)) == subset
    proc = ChunkProcessor(box, spec.grid)  # the same chunks in this process: the reference
    want = {k: proc.process(k, tmp_path / "ref").counts["feasible"] for k in subset}
    assert j.feasible == j.rows == sum(want.values()) > 0 and j.poses_done == j.total_poses
    ids = store.dataset(job.job_id).to_table().column("grasp_id").to_numpy()
    assert len(ids) == len(set(ids.tolist())) == sum(want.values())
    in_chunk = {k: int(((ids >= proc.plan.chunk_range(k)[0]) & (ids < proc.plan.chunk_range(k)[1])).sum()) for k in subset}
    assert in_chunk == want  # every row is one of the chosen chunks' feasible poses
    m = store.read_manifest(job.job_id)
    assert m["num_chunks"] == m["chunks_committed"] == 3 and len(store.list_chunk_files(job.job_id)) == 3

"""Evaluation jobs on the real two-node Ray cluster: same results as in-process, stored outputs, bad input."""

from __future__ import annotations

import hashlib
import json
from dataclasses import replace

import numpy as np
import pyarrow.parquet as pq
import pytest

from graspgrid.errors import SpecError
from graspgrid.geometry.grid import GridSpec
from graspgrid.io.poses_io import load_pose_set
from graspgrid.io.results_store import ResultsStore
from graspgrid.job_spec import GridJobSpec
from graspgrid.objects.catalog import resolve_object
from graspgrid.scoring.evaluation import evaluate_sampler
from graspgrid.scoring.evaluation_spec import EvaluationJobSpec, EvaluationSpec, RobustSpec
from graspgrid.scoring.reference import load_reference
from graspgrid.simulation.spec import SimulationSpec
from scheduler.dispatch import Scheduler
from scheduler.evaluations import ReferenceNotReadyError, UnknownJobError, bind_to_reference, submit_evaluation
from scheduler.jobs import IdempotencyConflictError, register_object, submit_job
from scheduler.ledger import Ledger

pytestmark = pytest.mark.cluster
REF_GRID = GridSpec(step=0.03, so3_level=0, chunk_size=2048)  # builtin box: 3 chunks, 548 feasible grasps simulated


@pytest.fixture(scope="module")
def reference(ray_cluster, tmp_path_factory):
    """A finished, simulated reference job of the built-in box; the scheduler keeps running for the tests."""
    tmp = tmp_path_factory.mktemp("evalref")
    box = resolve_object("builtin:box")
    ledger, store = Ledger(str(tmp / "ledger.sqlite")), ResultsStore(tmp / "store")
    register_object(ledger, store, box)
    job, _ = submit_job(ledger, GridJobSpec(box.object_id, REF_GRID, SimulationSpec()))
    sched = Scheduler(ledger, store, max_in_flight=2).start()
    ref = sched.wait_job(job.job_id, timeout=300)
    assert ref.state == "succeeded" and ref.simulated == ref.feasible > 0
    yield {"ledger": ledger, "store": store, "sched": sched, "job": ref, "obj": box}
    sched.stop()


@pytest.mark.slow  # in `make test-slow` (CI runs it): keeps `make test` near 5 min on 2 cores
def test_evaluation_job_equals_the_in_process_evaluation(reference):
    ledger, store, sched, ref = reference["ledger"], reference["store"], reference["sched"], reference["job"]
    spec = EvaluationSpec(
        sampler="antipodal",
        params={"alpha": "pi/6"},
        n=300,
        seed=3,
        eps=[0.2, 0.4],
        chunk_samples=100,
        robust=RobustSpec(eps=0.5, gamma=0.05),
        missed_k=5,
    )
    ev, created = submit_evaluation(ledger, store, ref.job_id, spec)
    assert created and ev.kind == "evaluation" and ev.num_chunks == 4
    stored = EvaluationJobSpec.from_dict(ev.spec)  # canonical params, simulate resolved from the reference
    assert stored.evaluation == replace(spec, params={"alpha": np.pi / 6, "s_min": 0.0, "qmc": "none"}, simulate=True)
    assert stored.reference_job_id == ref.job_id and stored.simulation == SimulationSpec()
    sched.wake()
    done = sched.wait_job(ev.job_id, timeout=300)
    assert done.state == "succeeded", ledger.job_errors(ev.job_id)
    assert done.rows == 300 and done.simulated == 300

    curves = json.loads(store.read_eval_file(ev.job_id, "curves.json"))
    local = evaluate_sampler(
        reference["obj"],
        load_reference(store.dataset_dir(ref.job_id)),
        replace(spec, params={"alpha": np.pi / 6}, simulate=True),
        sim_spec=SimulationSpec(),
    ).to_dict()
    for key in (
        "checkpoints",
        "coverage",
        "robust_coverage",
        "precision",
        "grid_precision",
        "missed",
        "attempts",
        "robust_set_size",
        "references",
        "params",
        "samples",
        "spec_hash",
    ):
        assert curves[key] == local[key], key
    assert 0 < curves["precision"][-1] < 1 and curves["references"] == ref.sim_succeeded
    cpu = np.array(curves["cpu_seconds"])
    assert np.all(np.diff(cpu) >= 0) and cpu[-1] > 0
    assert np.all(np.array(curves["sampling_cpu_seconds"]) <= cpu + 1e-9)

    # samples: three chunk files, 300 rows in sample order, simulated
    m = store.read_manifest(ev.job_id)
    files = store.list_chunk_files(ev.job_id)
    assert len(files) == 3 and m["rows"] == 300
    table = store.dataset(ev.job_id).to_table()
    assert table.num_rows == 300 and table.column("object_in_gripper").null_count == 0
    assert set(table.column("grasp_id").to_pylist()) == {-1}
    # a sample chunk run again writes the same bytes (idempotent, at-least-once safe)
    from workers.eval_task import run_sample_chunk

    committed = {c["chunk"]: c for c in ledger.committed(ev.job_id)}
    again = run_sample_chunk(store.uri, ev.job_id, ev.spec, 1)
    assert again["sha256"] == committed[1]["sha256"] and again["relpath"] == committed[1]["relpath"]
    assert hashlib.sha256(store.read_chunk_bytes(ev.job_id, again["relpath"])).hexdigest() == again["sha256"]
    assert len(store.list_chunk_files(ev.job_id)) == 3

    # plot and missed grasps
    assert store.read_eval_file(ev.job_id, "coverage.png")[:8] == b"\x89PNG\r\n\x1a\n"
    missed_path = store.job_dir(ev.job_id) + "/evaluation/missed.parquet"
    p, _q, _ = load_pose_set(missed_path)
    missed = pq.read_table(missed_path)
    d = missed.column("distance").to_numpy()
    assert len(p) == 5 and np.all(np.diff(d) <= 0)
    assert d.tolist() == [g["distance"] for g in curves["missed"]]

    # idempotent submission with a key
    uniform = EvaluationSpec(sampler="uniform", n=10)
    again1, c1 = submit_evaluation(ledger, store, ref.job_id, uniform, idempotency_key="k-1")
    again2, c2 = submit_evaluation(ledger, store, ref.job_id, uniform, idempotency_key="k-1")
    assert c1 and not c2 and again1.job_id == again2.job_id
    with pytest.raises(IdempotencyConflictError):
        submit_evaluation(ledger, store, ref.job_id, replace(uniform, seed=1), idempotency_key="k-1")
    ledger.request_cancel(again1.job_id)


def test_evaluation_bad_input_is_a_typed_error(reference, tmp_path):
    ledger, store, ref = reference["ledger"], reference["store"], reference["job"]
    uniform = EvaluationSpec(sampler="uniform", n=10)
    with pytest.raises(UnknownJobError, match="unknown reference job"):
        submit_evaluation(ledger, store, "0" * 32, uniform)
    with pytest.raises(SpecError, match="alpha"):  # its range is checked on the reference's object
        submit_evaluation(ledger, store, ref.job_id, EvaluationSpec(sampler="antipodal", params={"alpha": 3.0}, n=10))
    with pytest.raises(SpecError, match=r"n \(feasible samples\) must be in \[1, 50\]"):
        submit_evaluation(ledger, store, ref.job_id, replace(uniform, n=51), max_samples=50)
    with pytest.raises(SpecError, match="submitted as an EvaluationSpec"):
        submit_evaluation(ledger, store, ref.job_id, uniform.to_dict())
    with pytest.raises(SpecError, match="unknown gripper"):  # before any submission
        submit_evaluation(ledger, store, ref.job_id, replace(uniform, gripper="no_such_gripper", gripper_hash=""))
    # the gripper is the spec's: a known gripper other than the reference's is refused at submission
    from tests.graspgrid.test_evaluation_spec import second_gripper

    with pytest.MonkeyPatch.context() as mp:
        name = second_gripper(mp)
        with pytest.raises(SpecError, match=f"gripper: the evaluation names '{name}', but reference job"):
            submit_evaluation(ledger, store, ref.job_id, replace(uniform, gripper=name, gripper_hash=""))
    with pytest.raises(SpecError, match="simulate: reference job"):  # a feasible-only reference has no physics
        unsimulated = replace(ref, spec={**ref.spec, "simulation": None})
        bind_to_reference(unsimulated, replace(uniform, simulate=True))
    assert bind_to_reference(replace(ref, spec={**ref.spec, "simulation": None}), uniform).evaluation.simulate is False
    # references not finished: a ledger with no dispatch loop, so its jobs stay as created
    idle = Ledger(str(tmp_path / "idle.sqlite"))
    register_object(idle, store, reference["obj"])
    queued, _ = submit_job(idle, GridJobSpec(ref.object_id, REF_GRID))
    with pytest.raises(ReferenceNotReadyError, match="still queued"):
        submit_evaluation(idle, store, queued.job_id, uniform)
    idle.request_cancel(queued.job_id)
    with pytest.raises(SpecError, match="ended cancelled"):
        submit_evaluation(idle, store, queued.job_id, uniform)
    assert idle.list_jobs(kind="evaluation") == []
    idle.close()


def test_a_stored_version_1_evaluation_runs_as_before(reference):
    """A job stored in the flat form of version 1 (a ledger written before the spec was versioned) runs unchanged."""
    ledger, store, sched, ref = reference["ledger"], reference["store"], reference["sched"], reference["job"]
    spec = EvaluationSpec(
        sampler="approach", params={"alpha": 0.2, "beta": 0.1}, n=60, chunk_samples=30, seed=5, eps=[0.3], missed_k=3, omega="graspgrid-v1"
    )  # what a spec stored without omega means
    new, _ = submit_evaluation(ledger, store, ref.job_id, spec)
    job = EvaluationJobSpec.from_dict(new.spec)
    ev = job.evaluation
    flat = {
        "kind": "evaluation",
        "object_id": job.object_id,
        "reference_job_id": job.reference_job_id,
        "grid": job.grid.to_dict(),
        "sampler": ev.sampler,
        "params": dict(ev.params),
        "seed": ev.seed,
        "n": ev.n,
        "chunk_samples": ev.chunk_samples,
        "num_sample_chunks": ev.num_sample_chunks,
        "eps": list(ev.eps),
        "robust": None,
        "missed_k": ev.missed_k,
        "checkpoints": ev.checkpoints,
        "simulation": job.simulation.to_dict(),
    }
    assert EvaluationJobSpec.from_dict(flat) == job
    old, _ = ledger.create_job(
        object_id=job.object_id,
        spec=flat,
        grid_hash=ref.grid_hash,
        num_chunks=ev.num_sample_chunks + 1,
        total_poses=ev.n,
        kind="evaluation",
        gated=True,
    )
    sched.wake()
    done = [sched.wait_job(j.job_id, timeout=300) for j in (new, old)]
    assert [d.state for d in done] == ["succeeded", "succeeded"], [ledger.job_errors(d.job_id) for d in done]
    a, b = (json.loads(store.read_eval_file(d.job_id, "curves.json")) for d in done)
    for key in ("coverage", "precision", "grid_precision", "missed", "attempts", "params", "spec_hash", "spec"):
        assert a[key] == b[key], key


def _finished_reference_without_ray(ledger: Ledger, store: ResultsStore) -> str:
    """A succeeded, published grid job of the built-in box whose chunks were committed by hand (no workers)."""
    box = resolve_object("builtin:box")
    register_object(ledger, store, box)
    job, _ = submit_job(ledger, GridJobSpec(box.object_id, REF_GRID))
    for job_id, k, _ in ledger.claim(job.num_chunks):
        m = {"chunk": k, "relpath": f"r/{k}", "sha256": "0" * 64, "bytes": 1, "rows": 0, "poses": 1, "counts": {}}
        ledger.commit_chunk(job_id, k, m)
    ledger.mark_published(job.job_id)
    ref = ledger.get_job(job.job_id)
    assert ref.state == "succeeded" and ref.manifest_at is not None
    return ref.job_id


def test_concurrent_evaluations_never_overshoot_the_active_job_limit(tmp_path):
    """The active-job count is checked in the insert's transaction, as for grid jobs: of evaluations submitted
    at once under max_active, exactly as many as the limit allows are created; the rest are refused."""
    import threading
    from concurrent.futures import ThreadPoolExecutor

    from scheduler.ledger import ActiveJobLimitError

    ledger, store = Ledger(str(tmp_path / "ledger.sqlite")), ResultsStore(tmp_path / "store")
    ref_id = _finished_reference_without_ray(ledger, store)
    n = 8
    start = threading.Barrier(n)

    def submit(seed: int):
        start.wait()
        try:
            return submit_evaluation(ledger, store, ref_id, EvaluationSpec(sampler="uniform", n=10, seed=seed), max_active=1)
        except ActiveJobLimitError as e:
            return e

    with ThreadPoolExecutor(n) as pool:
        results = list(pool.map(submit, range(n)))
    created = [r for r in results if not isinstance(r, ActiveJobLimitError)]
    refused = [r for r in results if isinstance(r, ActiveJobLimitError)]
    assert len(created) == 1 and created[0][1] and len(refused) == n - 1
    assert all((e.active, e.limit) == (1, 1) for e in refused)
    assert [j.job_id for j in ledger.list_jobs(kind="evaluation")] == [created[0][0].job_id]
    assert ledger.count_active() == 1
    # an idempotent replay at the limit returns its job (the key is looked up before the count)
    ledger.request_cancel(created[0][0].job_id)
    first, made = submit_evaluation(ledger, store, ref_id, EvaluationSpec(sampler="uniform", n=10), idempotency_key="k", max_active=1)
    again, made_again = submit_evaluation(ledger, store, ref_id, EvaluationSpec(sampler="uniform", n=10), idempotency_key="k", max_active=1)
    assert made and not made_again and again.job_id == first.job_id
    with pytest.raises(ActiveJobLimitError):
        submit_evaluation(ledger, store, ref_id, EvaluationSpec(sampler="uniform", n=10, seed=1), max_active=1)
    ledger.close()


@pytest.mark.chaos
def test_worker_crash_mid_sample_write_changes_nothing(reference, tmp_path):
    """A worker dies half way through writing sample chunk 1: Ray retries it and the curves are unchanged."""
    import sqlite3

    store, ref = reference["store"], reference["job"]
    copy = tmp_path / "ledger.sqlite"  # a ledger of its own (one dispatch loop per ledger), with the reference
    with sqlite3.connect(copy) as dst:
        reference["ledger"]._db.backup(dst)
    ledger = Ledger(str(copy))
    env = {"GRASPGRID_FAULT_POINT": "mid_write", "GRASPGRID_FAULT_CHUNK": "1", "GRASPGRID_FAULT_ONCE": str(tmp_path / "fired")}
    sched = Scheduler(ledger, store, max_in_flight=2, task_options={"runtime_env": {"env_vars": env}}).start()
    spec = EvaluationSpec(sampler="approach", params={"alpha": 0.3, "beta": 0.2}, n=240, chunk_samples=80, seed=11, eps=[0.3])
    try:
        ev, _ = submit_evaluation(ledger, store, ref.job_id, spec)
        sched.wake()
        done = sched.wait_job(ev.job_id, timeout=300)
    finally:
        sched.stop()
    assert (tmp_path / "fired").exists() and done.state == "succeeded"
    assert ledger.chunk(ev.job_id, 1).attempts == 2
    assert len(store.list_chunk_files(ev.job_id)) == 3
    assert store.sweep_temporaries(ev.job_id) == 1  # the half-written temporary, never a visible chunk file
    curves = json.loads(store.read_eval_file(ev.job_id, "curves.json"))
    local = evaluate_sampler(reference["obj"], load_reference(store.dataset_dir(ref.job_id)), spec, sim_spec=SimulationSpec()).to_dict()
    assert curves["coverage"] == local["coverage"] and curves["precision"] == local["precision"]
    ledger.close()

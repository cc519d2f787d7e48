"""Evaluation jobs on the real two-node Ray cluster: same results as in-process, stored outputs, bad input."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from graspgrid.catalog import resolve_object
from graspgrid.errors import SpecError
from graspgrid.evaluation import evaluate_sampler
from graspgrid.grid import GridSpec
from graspgrid.poses_io import load_pose_set
from graspgrid.reference import load_reference
from graspgrid.simulation.spec import SimulationSpec
from scheduler.store import ResultsStore
from scheduler.dispatch import Scheduler
from scheduler.evaluations import ReferenceNotReadyError, UnknownJobError, submit_evaluation
from scheduler.jobs import register_object, submit_job
from scheduler.ledger import Ledger

pytestmark = pytest.mark.cluster
REF_GRID = GridSpec(step=0.02, so3_level=0, chunk_size=4096)  # builtin box: 15,312 poses, 1,152 feasible


@pytest.fixture(scope="module")
def reference(ray_cluster, tmp_path_factory):
    """A finished, simulated reference job of the built-in box; the scheduler keeps running for the tests."""
    tmp = tmp_path_factory.mktemp("evalref")
    box = resolve_object("builtin:box")
    ledger, store = Ledger(str(tmp / "ledger.sqlite")), ResultsStore(tmp / "store")
    register_object(ledger, store, box)
    job, _ = submit_job(ledger, box.object_id, REF_GRID, SimulationSpec().to_dict())
    sched = Scheduler(ledger, store, max_in_flight=2).start()
    ref = sched.wait_job(job["job_id"], timeout=300)
    assert ref["state"] == "succeeded" and ref["simulated"] == ref["feasible"] > 0
    yield {"ledger": ledger, "store": store, "sched": sched, "job": ref, "obj": box}
    sched.stop()


def test_evaluation_job_equals_the_in_process_evaluation(reference):
    ledger, store, sched, ref = reference["ledger"], reference["store"], reference["sched"], reference["job"]
    kw = dict(n=300, seed=3, eps=[0.2, 0.4])
    ev, created = submit_evaluation(ledger, store, ref["job_id"], sampler="antipodal", params={"alpha": "pi/6"},
                                    chunk_samples=100, robust={"eps": 0.5, "gamma": 0.05}, missed_k=5, **kw)
    assert created and ev["kind"] == "evaluation" and ev["num_chunks"] == 4
    sched.wake()
    done = sched.wait_job(ev["job_id"], timeout=300)
    assert done["state"] == "succeeded", ledger.job_errors(ev["job_id"])
    assert done["rows"] == 300 and done["simulated"] == 300

    curves = json.loads(store.read_eval_file(ev["job_id"], "curves.json"))
    local = evaluate_sampler(reference["obj"], load_reference(store.dataset_dir(ref["job_id"])), "antipodal",
                             {"alpha": np.pi / 6}, chunk=100, simulate=True, sim_spec=SimulationSpec(),
                             robust_eps=0.5, gamma=0.05, missed_k=5, **kw).to_dict()
    for key in ("checkpoints", "coverage", "robust_coverage", "precision", "grid_precision", "missed", "attempts",
                "robust_set_size", "references", "params", "samples"):
        assert curves[key] == local[key], key
    assert 0 < curves["precision"][-1] < 1 and curves["references"] == ref["sim_succeeded"]
    cpu = np.array(curves["cpu_seconds"])
    assert np.all(np.diff(cpu) >= 0) and cpu[-1] > 0
    assert np.all(np.array(curves["sampling_cpu_seconds"]) <= cpu + 1e-9)

    # samples: three chunk files, 300 rows in sample order, simulated
    m = store.read_manifest(ev["job_id"])
    files = store.list_chunk_files(ev["job_id"])
    assert len(files) == 3 and m["rows"] == 300
    table = store.dataset(ev["job_id"]).to_table()
    assert table.num_rows == 300 and table.column("object_in_gripper").null_count == 0
    assert set(table.column("grasp_id").to_pylist()) == {-1}
    # a sample chunk run again writes the same bytes (idempotent, at-least-once safe)
    from workers.eval_task import run_sample_chunk

    committed = {c["chunk"]: c for c in ledger.committed(ev["job_id"])}
    again = run_sample_chunk(store.uri, ev["job_id"], ev["spec"], 1)
    assert again["sha256"] == committed[1]["sha256"] and again["relpath"] == committed[1]["relpath"]
    assert hashlib.sha256(store.read_chunk_bytes(ev["job_id"], again["relpath"])).hexdigest() == again["sha256"]
    assert len(store.list_chunk_files(ev["job_id"])) == 3

    # plot and missed grasps
    assert store.read_eval_file(ev["job_id"], "coverage.png")[:8] == b"\x89PNG\r\n\x1a\n"
    missed_path = store.job_dir(ev["job_id"]) + "/evaluation/missed.parquet"
    p, q, _ = load_pose_set(missed_path)
    missed = pq.read_table(missed_path)
    d = missed.column("distance").to_numpy()
    assert len(p) == 5 and np.all(np.diff(d) <= 0)
    assert d.tolist() == [g["distance"] for g in curves["missed"]]

    # idempotent submission with a key
    again1, c1 = submit_evaluation(ledger, store, ref["job_id"], sampler="uniform", n=10, idempotency_key="k-1")
    again2, c2 = submit_evaluation(ledger, store, ref["job_id"], sampler="uniform", n=10, idempotency_key="k-1")
    assert c1 and not c2 and again1["job_id"] == again2["job_id"]
    ledger.request_cancel(again1["job_id"])


def test_evaluation_bad_input_is_a_typed_error(reference, tmp_path):
    ledger, store, ref = reference["ledger"], reference["store"], reference["job"]
    with pytest.raises(UnknownJobError, match="unknown reference job"):
        submit_evaluation(ledger, store, "0" * 32, sampler="uniform", n=10)
    with pytest.raises(SpecError, match="unknown sampler"):
        submit_evaluation(ledger, store, ref["job_id"], sampler="gaussian", n=10)
    with pytest.raises(SpecError, match="alpha"):
        submit_evaluation(ledger, store, ref["job_id"], sampler="antipodal", params={"alpha": 3.0}, n=10)
    with pytest.raises(SpecError, match="no parameter"):
        submit_evaluation(ledger, store, ref["job_id"], sampler="uniform", params={"beta": 0}, n=10)
    with pytest.raises(SpecError, match="n \\(feasible samples\\)"):
        submit_evaluation(ledger, store, ref["job_id"], sampler="uniform", n=0)
    with pytest.raises(SpecError, match="gamma"):
        submit_evaluation(ledger, store, ref["job_id"], sampler="uniform", n=5, robust={"eps": 0.1, "gamma": 2})
    # references not finished: a ledger with no dispatch loop, so its jobs stay as created
    idle = Ledger(str(tmp_path / "idle.sqlite"))
    register_object(idle, store, reference["obj"])
    queued, _ = submit_job(idle, ref["object_id"], REF_GRID)
    with pytest.raises(ReferenceNotReadyError, match="still queued"):
        submit_evaluation(idle, store, queued["job_id"], sampler="uniform", n=10)
    idle.request_cancel(queued["job_id"])
    with pytest.raises(SpecError, match="ended cancelled"):
        submit_evaluation(idle, store, queued["job_id"], sampler="uniform", n=10)
    assert idle.list_jobs(kind="evaluation") == []
    idle.close()


@pytest.mark.chaos
def test_worker_crash_mid_sample_write_changes_nothing(reference, tmp_path):
    """A worker dies half way through writing sample chunk 1: Ray retries it and the curves are unchanged."""
    import sqlite3

    store, ref = reference["store"], reference["job"]
    copy = tmp_path / "ledger.sqlite"  # a ledger of its own (one dispatch loop per ledger), with the reference
    with sqlite3.connect(copy) as dst:
        reference["ledger"]._db.backup(dst)
    ledger = Ledger(str(copy))
    env = {"GRASPGRID_FAULT_POINT": "mid_write", "GRASPGRID_FAULT_CHUNK": "1",
           "GRASPGRID_FAULT_ONCE": str(tmp_path / "fired")}
    sched = Scheduler(ledger, store, max_in_flight=2, task_options={"runtime_env": {"env_vars": env}}).start()
    kw = dict(sampler="approach", params={"alpha": 0.3, "beta": 0.2}, n=240, chunk_samples=80, seed=11, eps=[0.3])
    try:
        ev, _ = submit_evaluation(ledger, store, ref["job_id"], **kw)
        sched.wake()
        done = sched.wait_job(ev["job_id"], timeout=300)
    finally:
        sched.stop()
    assert (tmp_path / "fired").exists() and done["state"] == "succeeded"
    assert ledger.chunk(ev["job_id"], 1)["attempts"] == 2
    assert len(store.list_chunk_files(ev["job_id"])) == 3
    assert store.sweep_temporaries(ev["job_id"]) == 1  # the half-written temporary, never a visible chunk file
    curves = json.loads(store.read_eval_file(ev["job_id"], "curves.json"))
    local = evaluate_sampler(reference["obj"], load_reference(store.dataset_dir(ref["job_id"])), kw["sampler"],
                             kw["params"], n=240, chunk=80, seed=11, eps=[0.3], simulate=True,
                             sim_spec=SimulationSpec()).to_dict()
    assert curves["coverage"] == local["coverage"] and curves["precision"] == local["precision"]
    ledger.close()

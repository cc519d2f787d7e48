"""Benchmark jobs (an uploaded grasp set scored against a reference) on the real two-node Ray cluster."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from graspgrid.errors import SpecError
from graspgrid.geometry.grid import GridSpec
from graspgrid.geometry.transforms import poses_to_matrices
from graspgrid.grippers.builtins import builtin_gripper
from graspgrid.io.grasp_formats import GraspSet, read_grasp_set, write_grasp_set
from graspgrid.io.grasp_set_store import load_grasp_set, put_grasp_set
from graspgrid.io.results_store import ResultsStore
from graspgrid.job_spec import GridJobSpec
from graspgrid.objects.catalog import resolve_object
from graspgrid.scoring.benchmark_spec import BenchmarkJobSpec
from graspgrid.scoring.reference import load_reference
from graspgrid.simulation.spec import SimulationSpec
from scheduler.benchmarks import UnknownGraspSetError, submit_benchmark
from scheduler.dispatch import Scheduler
from scheduler.jobs import register_object, submit_job
from scheduler.ledger import Ledger

pytestmark = pytest.mark.cluster
REF_GRID = GridSpec(step=0.03, so3_level=0, chunk_size=2048)


@pytest.fixture(scope="module")
def reference(ray_cluster, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("benchref")
    box = resolve_object("builtin:box")
    ledger, store = Ledger(str(tmp / "ledger.sqlite")), ResultsStore(tmp / "store")
    register_object(ledger, store, box)
    job, _ = submit_job(ledger, GridJobSpec(box.object_id, REF_GRID, SimulationSpec()))
    sched = Scheduler(ledger, store, max_in_flight=2).start()
    ref = sched.wait_job(job.job_id, timeout=300)
    assert ref.state == "succeeded" and ref.sim_succeeded > 0
    yield {"ledger": ledger, "store": store, "sched": sched, "job": ref, "R": load_reference(store.dataset_dir(ref.job_id))}
    sched.stop()


def _upload(store, poses, scores=None, name="set", fmt="npz", gripper="franka_panda"):
    """A set as a user uploads it: written in ``fmt``, read back (validated, converted), stored."""
    g = builtin_gripper(gripper)
    data = write_grasp_set(GraspSet(poses, scores, fmt, name), fmt, gripper=g)
    gs = read_grasp_set(data, fmt, gripper=g, name=name)
    meta, created = put_grasp_set(store, gs, gripper=gripper, gripper_hash=g.content_hash())
    assert created and load_grasp_set(store, meta["id"])[0] == meta
    return meta


def _run(reference, meta, **request):
    ledger, store, sched = reference["ledger"], reference["store"], reference["sched"]
    job, created = submit_benchmark(ledger, store, reference["job"].job_id, meta["id"], request)
    assert created and job.kind == "benchmark"
    sched.wake()
    done = sched.wait_job(job.job_id, timeout=300)
    assert done.state == "succeeded", ledger.job_errors(job.job_id)
    return done, json.loads(store.read_eval_file(job.job_id, "score.json"))


def test_the_references_own_successes_score_precision_1_and_cov1_1(reference):
    R = reference["R"]
    poses = poses_to_matrices(R.positions, R.quats)
    meta = _upload(reference["store"], poses, scores=np.arange(len(R), dtype=float), name="own successes")
    done, score = _run(reference, meta, chunk_samples=16, robust={"eps": 0.5, "gamma": 0.05})
    assert done.num_chunks == -(-len(R) // 16) + 1 and done.rows == len(R)
    assert score["grasps"] == score["feasible"] == score["succeeded"] == len(R)
    assert score["precision"] == 1.0 and set(score["cov1"].values()) == {1.0}
    assert score["robust_set_size"] > 0 and set(score["robust_cov1"].values()) == {1.0}
    assert score["top_k"]["k"][-1] == len(R) and score["top_k"]["precision"][-1] == 1.0
    assert score["label"] == "own successes" and score["format"] == "npz"
    store = reference["store"]
    assert store.read_eval_file(done.job_id, "coverage.png")[:8] == b"\x89PNG\r\n\x1a\n"

    # a chunk run again gives the same bytes (idempotent under at-least-once delivery)
    from workers.benchmark_task import run_grasp_chunk

    committed = {c["chunk"]: c for c in reference["ledger"].committed(done.job_id)}
    again = run_grasp_chunk(store.uri, done.job_id, done.spec, 1)
    assert again["sha256"] == committed[1]["sha256"] and again["relpath"] == committed[1]["relpath"]
    assert hashlib.sha256(store.read_chunk_bytes(done.job_id, again["relpath"])).hexdigest() == again["sha256"]


def test_random_poses_score_precision_near_0(reference):
    rng = np.random.default_rng(11)
    n = 200
    q = rng.normal(size=(n, 4))
    p = rng.uniform(-0.15, 0.15, size=(n, 3))
    meta = _upload(reference["store"], poses_to_matrices(p, q / np.linalg.norm(q, axis=1, keepdims=True)), name="random", fmt="npy")
    done, score = _run(reference, meta, chunk_samples=100, eps=[0.3])
    assert score["grasps"] == n and score["feasible"] < 0.1 * n and score["precision"] <= 0.05
    assert score["infeasible"]["collision"] + score["infeasible"]["empty"] == n - score["feasible"]
    assert done.feasible == score["feasible"] and list(score["cov1"]) == ["0.3"]


def test_bad_benchmarks_are_refused_before_anything_runs(reference):
    ledger, store, ref = reference["ledger"], reference["store"], reference["job"]
    with pytest.raises(UnknownGraspSetError, match="unknown grasp set"):
        submit_benchmark(ledger, store, ref.job_id, "0" * 16)
    R = reference["R"]
    other = _upload(store, poses_to_matrices(R.positions[:5], R.quats[:5]), gripper="robotiq_2f85")
    with pytest.raises(SpecError, match="gripper"):
        submit_benchmark(ledger, store, ref.job_id, other["id"])
    panda = _upload(store, poses_to_matrices(R.positions[:4], R.quats[:4]), name="four")
    with pytest.raises(SpecError, match="unknown benchmark fields"):
        submit_benchmark(ledger, store, ref.job_id, panda["id"], {"sampler": "uniform"})
    with pytest.raises(SpecError, match="eps"):
        submit_benchmark(ledger, store, ref.job_id, panda["id"], {"eps": [-1]})
    job, _ = submit_benchmark(ledger, store, ref.job_id, panda["id"], {"chunk_samples": 2})
    assert BenchmarkJobSpec.from_dict(job.spec).benchmark.eps is not None  # resolved from the reference
    ledger.request_cancel(job.job_id)

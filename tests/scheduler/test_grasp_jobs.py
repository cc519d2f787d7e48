"""Grasp jobs in the ledger: sequential dispatch (batch k after batch k-1's commit), the final batch, bad input."""

from __future__ import annotations

import pytest

from graspgrid.errors import SpecError
from graspgrid.io.results_store import ResultsStore
from graspgrid.objects.catalog import resolve_object
from graspgrid.scoring.grasp_job import GraspJobSpec, NoFeasibleGraspError
from scheduler.grasp_jobs import submit_grasp_job
from scheduler.jobs import UnknownObjectError, register_object
from scheduler.ledger import Ledger


def _entry(k: int, **extra) -> dict:
    return {"chunk": k, "relpath": f"c{k}", "sha256": "0" * 64, "bytes": 1, "rows": 4, "poses": 4, "counts": {"feasible": 4}, **extra}


def _claimed(ledger) -> list[int]:
    return [k for _, k, _ in ledger.claim(16)]


def test_a_sequential_job_dispatches_one_batch_at_a_time_and_ends_at_its_final_batch():
    ledger = Ledger(":memory:")
    job, _ = ledger.create_job(
        object_id="o", spec={"kind": "grasps"}, grid_hash="h", num_chunks=6, total_poses=24, kind="grasps", sequential=True
    )
    assert _claimed(ledger) == [0]
    assert _claimed(ledger) == [], "batch 1 waits for batch 0's commit"
    assert ledger.recover() == 1  # a controller restart: batch 0 goes back to pending and is claimed again
    assert _claimed(ledger) == [0]
    assert ledger.commit_chunk(job.job_id, 0, _entry(0, simulated=4, sim_succeeded=3))
    assert _claimed(ledger) == [1]
    assert ledger.commit_chunk(job.job_id, 1, _entry(1, simulated=4, sim_succeeded=2, final=True))
    j = ledger.get_job(job.job_id)
    assert (j.state, j.num_chunks, j.chunks_done, j.sim_succeeded, j.simulated) == ("succeeded", 2, 2, 5, 8)
    assert _claimed(ledger) == []
    assert not ledger.commit_chunk(job.job_id, 1, _entry(1, final=True)), "a batch committed twice counts once"


def test_a_failed_batch_fails_the_job_at_once():
    ledger = Ledger(":memory:")
    job, _ = ledger.create_job(
        object_id="o", spec={"kind": "grasps"}, grid_hash="h", num_chunks=6, total_poses=24, kind="grasps", sequential=True
    )
    assert _claimed(ledger) == [0]
    assert ledger.fail_chunk(job.job_id, 0, "SimulationDivergedError: x", retry=False, max_submissions=3) == "failed"
    j = ledger.get_job(job.job_id)
    assert j.state == "failed" and "1 of 6 chunks failed" in j.error
    assert _claimed(ledger) == []


@pytest.fixture(scope="module")
def box_store(tmp_path_factory):
    root = tmp_path_factory.mktemp("gjstore")
    store, ledger = ResultsStore(root), Ledger(":memory:")
    box = resolve_object("builtin:box")
    register_object(ledger, store, box)
    return store, ledger, box


def test_submit_stores_the_spec_and_checks_the_limits(box_store):
    store, ledger, box = box_store
    spec = GraspJobSpec(object_id=box.object_id, n=20, budget_s=30, batch=16, seed=1)
    job, created = submit_grasp_job(ledger, store, spec, obj=box)
    assert created and job.kind == "grasps" and job.num_chunks == spec.num_batches == 63  # 50 n simulations in batches of 16
    stored = GraspJobSpec.from_dict(job.spec)
    assert stored.simulation["gripper"] == "franka_panda" and stored.simulation["density"] == box.mass_properties.density
    with pytest.raises(SpecError, match=r"n must be in \[1, 10\]"):
        submit_grasp_job(ledger, store, spec, obj=box, max_n=10)
    with pytest.raises(SpecError, match=r"budget_s must be in \(0, 10\]"):
        submit_grasp_job(ledger, store, spec, obj=box, max_budget_s=10)
    with pytest.raises(UnknownObjectError):
        submit_grasp_job(ledger, store, GraspJobSpec(object_id="0123456789abcdef", n=5, budget_s=5))


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("n", 0, r"^n must be"),
        ("n", -3, r"^n must be"),
        ("budget_s", 0, r"budget_s must be > 0"),
        ("budget_s", -1, r"budget_s"),
        ("batch", 0, r"^batch"),
    ],
)
def test_bad_numbers_are_refused_naming_the_field(field, value, match):
    kw = {"object_id": "o", "n": 5, "budget_s": 5.0, field: value}
    with pytest.raises(SpecError, match=match):
        GraspJobSpec(**kw)


def test_an_object_without_feasible_grasps_is_refused_naming_the_candidates_tried(box_store, tmp_path):
    import trimesh

    from graspgrid.objects.mesh import load_object

    store, ledger, _ = box_store
    # a 14 cm ball: every antipodal chord (>= 12 cm) is wider than the Panda opens (8 cm)
    ball = load_object(
        trimesh.exchange.ply.export_ply(trimesh.creation.icosphere(subdivisions=2, radius=0.07)), file_type="ply", name="ball"
    )
    register_object(ledger, store, ball)
    with pytest.raises(NoFeasibleGraspError, match=r"no feasible grasp for gripper 'franka_panda' after 300 candidates"):
        submit_grasp_job(ledger, store, GraspJobSpec(object_id=ball.object_id, n=5, budget_s=5), obj=ball, search_limit=300)
    assert not [j for j in ledger.list_jobs(kind="grasps") if j.object_id == ball.object_id], "nothing was queued"

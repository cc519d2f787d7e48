"""Scoring an external grasp set against a simulated dense reference, in-process (no Ray)."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from graspgrid.errors import SpecError
from graspgrid.geometry.transforms import poses_to_matrices
from graspgrid.scoring.benchmark_spec import BenchmarkJobSpec, BenchmarkSpec
from graspgrid.scoring.evaluation_spec import RobustSpec
from graspgrid.scoring.grasp_set_score import check_grasp_chunk, chunk_from_table, grasp_chunk_table, score_in_process
from graspgrid.simulation.spec import SimulationSpec

SET_ID = "0123456789abcdef"


@pytest.fixture(scope="module")
def sim_reference(tmp_path_factory):
    """The builtin box's grid at 3 cm / L = 0, simulated: R = the grasps that held the box."""
    from graspgrid.geometry.grid import GridSpec
    from graspgrid.objects.catalog import resolve_object
    from graspgrid.pipeline import ChunkProcessor
    from graspgrid.scoring.reference import load_reference

    obj = resolve_object("builtin:box")
    out = tmp_path_factory.mktemp("simref")
    proc = ChunkProcessor(obj, GridSpec(step=0.03, so3_level=0, chunk_size=4096), sim_spec=SimulationSpec())
    for k in range(proc.plan.num_chunks):
        proc.process(k, out)
    ref = load_reference(out)
    assert ref.labels == "simulated" and 0 < len(ref) < ref.feasible
    return obj, ref


def _spec(n, **kw):
    return BenchmarkSpec(grasp_set=SET_ID, grasps=n, chunk_samples=kw.pop("chunk_samples", 64), **kw)


def test_the_references_own_successes_score_precision_1_and_cov1_1(sim_reference):
    obj, ref = sim_reference
    poses = poses_to_matrices(ref.positions, ref.quats)
    scores = np.linspace(1.0, 0.0, len(ref))
    spec = _spec(len(ref), robust=RobustSpec(eps=0.5, gamma=0.05))  # the default γ 0.5 leaves no robust grasp on this grid
    res = score_in_process(obj, ref, poses, spec, sim_spec=SimulationSpec(), scores=scores).to_dict()
    assert res["grasps"] == res["feasible"] == res["succeeded"] == len(ref)
    assert res["precision"] == 1.0 and res["feasible_share"] == 1.0
    assert set(res["cov1"].values()) == {1.0} and set(res["cov1_successful"].values()) == {1.0}
    # every reference grasp is in the set: distance 0 up to the quaternion round trip of its pose
    assert res["cov2"] == pytest.approx(1.0, abs=1e-9) and res["cov3"] == pytest.approx(1.0, abs=1e-9)
    assert res["robust_set_size"] > 0 and set(res["robust_cov1"].values()) == {1.0}
    assert res["missed"][0]["distance"] < 1e-9
    # top-k by score: precision 1 all along, cov1 grows with k up to 1
    top = res["top_k"]
    assert top["k"][-1] == len(ref) and top["precision"] == [1.0] * len(top["k"])
    for curve in top["cov1"].values():
        assert np.all(np.diff(curve) >= 0) and curve[-1] == 1.0 and curve[0] < 1.0


def test_random_poses_score_precision_near_0_mostly_infeasible(sim_reference):
    obj, ref = sim_reference
    rng = np.random.default_rng(5)
    n = 300
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    p = rng.uniform(-0.15, 0.15, size=(n, 3))
    res = score_in_process(obj, ref, poses_to_matrices(p, q), _spec(n, eps=[0.2, 0.5]), sim_spec=SimulationSpec()).to_dict()
    assert res["grasps"] == n and res["feasible"] < 0.1 * n
    assert res["infeasible"]["collision"] + res["infeasible"]["empty"] == n - res["feasible"]
    assert res["infeasible"]["empty"] > 0.5 * n  # most random poses hold no object between the fingers
    assert res["precision"] <= 0.05 and res["top_k"] is None
    assert res["curves"]["n"][-1] == n and res["curves"]["feasible"][-1] == res["feasible"]
    assert res["cov1"]["0.5"] >= res["cov1"]["0.2"]


def test_a_rerun_of_a_chunk_writes_identical_bytes(sim_reference):
    from graspgrid.filtering import make_filter
    from graspgrid.simulation.rollout import GraspSimulator

    obj, ref = sim_reference
    poses = poses_to_matrices(ref.positions[:40], ref.quats[:40])
    rng = np.random.default_rng(1)
    poses[::3, :3, 3] += rng.normal(scale=0.02, size=(len(poses[::3]), 3))  # some moved into collision / empty space
    gripper = ref.spec.gripper_description()
    filt = make_filter(obj, gripper, poses="scattered")  # stateless; a fresh simulator each time, as a fresh worker

    def once() -> bytes:
        sim = GraspSimulator(obj, SimulationSpec(), gripper=gripper)
        try:
            part = check_grasp_chunk(poses, feasibility=filt, simulator=sim)
        finally:
            sim.close()
        sink = pa.BufferOutputStream()
        pq.write_table(grasp_chunk_table(part, 100, {"chunk": 1}), sink, compression="zstd")
        return sink.getvalue().to_pybytes()

    a, b = once(), once()
    assert a == b
    table = pq.read_table(pa.BufferReader(a))
    assert table.column("grasp_id").to_pylist() == list(range(100, 100 + len(poses)))
    p, _q, outcomes, success = chunk_from_table(table, simulated=True)
    assert np.allclose(p, poses[:, :3, 3])
    infeasible = outcomes != 0
    assert infeasible.any() and not success[infeasible].any()  # infeasible grasps are failures
    assert table.column("object_in_gripper").null_count == int(infeasible.sum())


def test_spec_validation_and_binding(sim_reference):
    _obj, ref = sim_reference
    with pytest.raises(SpecError, match="grasp_set"):
        BenchmarkSpec(grasp_set="../etc", grasps=3)
    with pytest.raises(SpecError, match="grasps"):
        BenchmarkSpec(grasp_set=SET_ID, grasps=0)
    spec = _spec(130).with_reference_eps(ref.spec)
    assert len(spec.eps) == 2 and spec.robust == RobustSpec(eps=max(spec.eps), gamma=0.5)
    assert spec.num_grasp_chunks == 3 and spec.chunk_range(2) == (128, 130)
    job = BenchmarkJobSpec(spec, "a" * 16, "b" * 32, ref.spec, SimulationSpec())
    again = BenchmarkJobSpec.from_dict(job.to_dict())
    assert again == job and again.content_hash() == job.content_hash()
    with pytest.raises(SpecError, match="gripper"):
        BenchmarkJobSpec(
            BenchmarkSpec(grasp_set=SET_ID, grasps=3, gripper="robotiq_2f85", eps=[0.1], robust={"eps": 0.1}), "a", "b", ref.spec
        )

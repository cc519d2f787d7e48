"""``graspgrid score``: grasp sets in two formats and a sampler evaluation scored against the builtin box's reference.

The reference (3 cm / L = 0, simulated) is made in this process by the worker's own ``run_chunk``; ``score`` and
``evaluate`` run their jobs through the scheduler on the shared loopback Ray cluster (``--ray-address``).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from cli.common import LEDGER_NAME
from cli.main import main
from graspgrid.geometry.grid import GridSpec
from graspgrid.geometry.transforms import poses_to_matrices
from graspgrid.grippers.builtins import builtin_gripper
from graspgrid.io.grasp_formats import GraspSet, write_grasp_set
from graspgrid.io.results_store import ResultsStore
from graspgrid.job_spec import GridJobSpec
from graspgrid.objects.catalog import resolve_object
from graspgrid.scoring.reference import load_reference
from graspgrid.simulation.spec import SimulationSpec
from scheduler.dispatch import write_manifest
from scheduler.jobs import register_object, submit_job
from scheduler.ledger import Ledger

pytestmark = pytest.mark.cluster


@pytest.fixture(scope="module")
def cluster(ray_cluster):
    return ray_cluster  # the session's two-node loopback cluster (tests/cli/conftest.py stops it at the end)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    from workers.chunk_task import run_chunk

    root = tmp_path_factory.mktemp("scorestore")
    store, ledger = ResultsStore(root), Ledger(str(root / LEDGER_NAME))
    box = resolve_object("builtin:box")
    register_object(ledger, store, box)
    job, _ = submit_job(ledger, GridJobSpec(box.object_id, GridSpec(step=0.03, so3_level=0, chunk_size=2048), SimulationSpec()))
    while claimed := ledger.claim(16):
        for job_id, k, spec in claimed:
            ledger.commit_chunk(job_id, k, run_chunk(store.uri, job_id, spec, k))
    write_manifest(ledger, store, job.job_id)
    ledger.mark_published(job.job_id)
    ledger.close()
    return root, job.job_id, load_reference(store.dataset_dir(job.job_id))


def _cli(capsys, *args):
    capsys.readouterr()
    code = main([str(a) for a in args])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


@pytest.mark.slow  # in `make test-slow` (CI runs it): keeps `make test` near 5 min on 2 cores
def test_score_two_formats_and_an_evaluation_side_by_side(cluster, reference, tmp_path, capsys):
    root, ref_id, R = reference
    panda = builtin_gripper("franka_panda")
    own = tmp_path / "own.h5"
    own.write_bytes(
        write_grasp_set(GraspSet(poses_to_matrices(R.positions, R.quats), None, "acronym_h5", "own"), "acronym_h5", gripper=panda)
    )
    rng = np.random.default_rng(2)
    q = rng.normal(size=(120, 4))
    T = poses_to_matrices(rng.uniform(-0.15, 0.15, (120, 3)), q / np.linalg.norm(q, axis=1, keepdims=True))
    rand = tmp_path / "random.npz"
    rand.write_bytes(write_grasp_set(GraspSet(T, rng.uniform(size=120), "npz", "random"), "npz", gripper=panda))
    common = ["--store", root, "--ray-address", cluster.address, "-q"]

    code, out, err = _cli(capsys, "evaluate", "--job", ref_id, "--sampler", "antipodal", "--n", 60, "--chunk-samples", 60, *common)
    assert code == 0, err
    eid = json.loads(out.strip().splitlines()[-1])["evaluation_id"]

    report = tmp_path / "report"
    code, out, err = _cli(
        capsys, "score", "--reference", ref_id, "--grasps", own, "--grasps", rand, "--evaluation", eid, "--report", report, *common
    )
    assert code == 0, err
    summary = json.loads(out.strip().splitlines()[-1])
    by = {s["label"]: s for s in summary["grasp_sets"]}
    assert by["own"]["format"] == "acronym_h5" and by["random"]["format"] == "npz"
    assert by["own"]["precision"] == 1.0 and set(by["own"]["cov1"].values()) == {1.0} and by["own"]["grasps"] == len(R)
    assert by["random"]["precision"] <= 0.05 and by["random"]["feasible"] < 12
    score = json.loads(open(by["random"]["score"]).read())
    assert score["top_k"]["k"][-1] == 120  # the npz carried scores: top-k curves

    doc = json.loads((report / "report.json").read_text())
    assert [e["kind"] for e in doc["entries"]] == ["grasp_set", "grasp_set", "sampler"]
    assert doc["entries"][2]["id"] == eid and doc["entries"][2]["grasps"] == 60
    md = (report / "report.md").read_text()
    assert "| own | grasp_set | " in md and "antipodal" in md and "coverage.png" in md
    assert (report / "coverage.png").read_bytes()[:4] == b"\x89PNG"

    # the same set again: the finished benchmark is found (idempotency key), nothing runs twice
    code, out, _ = _cli(capsys, "score", "--job", ref_id, "--grasps", own, *common)
    assert code == 0 and json.loads(out.strip().splitlines()[-1])["grasp_sets"][0]["benchmark_id"] == by["own"]["benchmark_id"]


def test_a_failed_benchmark_is_scored_again_not_returned(cluster, reference, tmp_path, capsys):
    """An earlier benchmark of the same set and options that failed (here: its only grasp chunk failed for good, as
    the dispatcher records it after the retries) is not returned again: score runs a new job under the next key."""
    from cli.cmd_score import score_key
    from graspgrid.io.grasp_formats import read_grasp_set
    from graspgrid.io.grasp_set_store import put_grasp_set
    from graspgrid.scoring.metrics import omega_value
    from scheduler.benchmarks import submit_benchmark

    root, ref_id, R = reference
    panda = builtin_gripper("franka_panda")
    f = tmp_path / "first8.npz"
    f.write_bytes(write_grasp_set(GraspSet(poses_to_matrices(R.positions[:8], R.quats[:8]), None, "npz", "first8"), "npz", gripper=panda))
    store, ledger = ResultsStore(root), Ledger(str(root / LEDGER_NAME))
    try:
        meta, _ = put_grasp_set(
            store, read_grasp_set(f.read_bytes(), gripper=panda, name="first8"), gripper="franka_panda", gripper_hash=panda.content_hash()
        )
        request = {"chunk_samples": 1000, "eps": None, "robust": None, "omega": omega_value("paper")}  # `score`'s defaults
        key = score_key(ref_id, meta["id"], request)
        failed, created = submit_benchmark(ledger, store, ref_id, meta["id"], request, idempotency_key=key)
        assert created
        claimed = [(j, k) for j, k, _spec in ledger.claim(16) if j == failed.job_id]
        assert claimed == [(failed.job_id, 0)]  # the scoring chunk waits for it (gated)
        ledger.fail_chunk(failed.job_id, 0, "worker died", retry=False, max_submissions=1)
        assert ledger.get_job(failed.job_id).state == "failed"
    finally:
        ledger.close()

    common = ["--store", root, "--ray-address", cluster.address]
    code, out, err = _cli(capsys, "score", "--reference", ref_id, "--grasps", f, *common)
    assert code == 0, err
    rerun = json.loads(out.strip().splitlines()[-1])["grasp_sets"][0]
    assert rerun["benchmark_id"] != failed.job_id and rerun["precision"] == 1.0 and rerun["grasps"] == 8
    said = " ".join(err.split())  # rich wraps the message at the console's width
    assert f"its benchmark {failed.job_id} failed" in said and "scoring it again" in said, err
    ledger = Ledger(str(root / LEDGER_NAME))
    try:
        assert [j.job_id for j in ledger.list_jobs_by_key(f"{key}#rerun1")] == [rerun["benchmark_id"]]  # the rerun's key
    finally:
        ledger.close()
    code, out, _ = _cli(capsys, "score", "--reference", ref_id, "--grasps", f, *common, "-q")  # succeeded now: reused
    assert code == 0 and json.loads(out.strip().splitlines()[-1])["grasp_sets"][0]["benchmark_id"] == rerun["benchmark_id"]


def test_bad_input_exits_2_naming_it(reference, tmp_path, capsys):
    root, ref_id, _R = reference
    code, _, err = _cli(capsys, "score", "--reference", ref_id, "--grasps", tmp_path / "missing.npz", "--store", root, "-q")
    assert code == 2 and "missing.npz" in err
    T = np.tile(np.eye(4), (4, 1, 1))
    T[2, :3, 3] = np.nan
    bad = tmp_path / "bad.npy"
    np.save(bad, T)
    code, _, err = _cli(capsys, "score", "--reference", ref_id, "--grasps", bad, "--store", root, "-q")
    assert code == 2 and "bad.npy" in err and "row 2" in err, err
    code, _, err = _cli(capsys, "score", "--reference", "0" * 32, "--grasps", bad, "--store", root, "-q")
    assert code == 2 and "unknown reference job" in err
    with pytest.raises(SystemExit) as usage:  # argparse's usage error
        _cli(capsys, "score", "--grasps", bad, "--store", root, "-q")
    assert usage.value.code == 2 and "required: --reference" in capsys.readouterr().err
    code, _, err = _cli(capsys, "score", "--reference", ref_id, "--evaluation", ref_id, "--store", root, "-q")
    assert code == 2 and "not an evaluation job" in err

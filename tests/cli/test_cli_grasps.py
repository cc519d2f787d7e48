"""``graspgrid grasps`` end to end on the builtin box: the shared loopback Ray cluster, real MuJoCo, the exports read back.

Small jobs (n = 20, batches of 16). The held grasps are scored with ``graspgrid score`` against a coarse simulated
reference of the box (3 cm / L = 0, made in this process as in test_cli_score.py).
"""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from cli.common import LEDGER_NAME
from cli.main import main
from graspgrid.geometry.grid import GridSpec
from graspgrid.geometry.transforms import matrices_to_poses
from graspgrid.io.results_store import ResultsStore
from graspgrid.job_spec import GridJobSpec
from graspgrid.objects.catalog import resolve_object
from graspgrid.scoring.metrics import OMEGA_PAPER, rho
from graspgrid.simulation.spec import SimulationSpec
from scheduler.dispatch import write_manifest
from scheduler.jobs import register_object, submit_job
from scheduler.ledger import Ledger


def _cli(capsys, *args):
    capsys.readouterr()
    code = main([str(a) for a in args])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def _grasps(capsys, cluster, store, out, *extra):
    code, stdout, err = _cli(
        capsys, "grasps", "--object", "builtin:box", "--n", 20, "--batch", 16, "--budget-s", 600, "--store", store,
        "--out", out, "--ray-address", cluster.address, "-q", *extra,
    )  # fmt: skip
    assert code == 0, err
    return json.loads(stdout.strip().splitlines()[-1])


@pytest.mark.cluster
def test_grasps_returns_n_diverse_held_grasps_in_every_format(ray_cluster, tmp_path, capsys):
    a = _grasps(capsys, ray_cluster, tmp_path / "a", tmp_path / "out_a", "--seed", 4)
    assert a["state"] == "succeeded" and a["stop"] == "held" and a["result"]["grasps"] == 20
    assert a["held"] >= 20 and a["simulated"] <= 16 * a["batches"] and a["batches"] == a["result"]["batches"]
    npz = np.load(tmp_path / "out_a" / "grasps.npz")
    T = npz["transforms"]
    assert T.shape == (20, 4, 4) and set(npz["labels"].tolist()) == {1}
    with h5py.File(tmp_path / "out_a" / "grasps.h5") as h5:
        np.testing.assert_array_equal(h5["grasps/transforms"][()], T)
        assert set(h5["grasps/qualities/graspgrid_mujoco/object_in_gripper"][()].tolist()) == {1}
    gg = json.loads((tmp_path / "out_a" / "grasps.json").read_text())
    assert len(gg["grasps"]["transforms"]) == 20 and all(gg["grasps"]["object_in_gripper"])
    t, q = matrices_to_poses(T)
    d = rho(t[:, None], q[:, None], t[None], q[None], omega=OMEGA_PAPER)
    assert d[~np.eye(20, dtype=bool)].min() > 0, "20 distinct grasps"

    # the same request again in the same store: the finished job is found, nothing runs again
    again = _grasps(capsys, ray_cluster, tmp_path / "a", tmp_path / "out_a2", "--seed", 4)
    assert again["job_id"] == a["job_id"] and again["seconds"] == 0.0
    np.testing.assert_array_equal(np.load(tmp_path / "out_a2" / "grasps.npz")["transforms"], T)


@pytest.mark.cluster
@pytest.mark.slow
def test_the_same_seed_and_batch_give_the_same_grasps_in_a_fresh_store(ray_cluster, tmp_path, capsys):
    a = _grasps(capsys, ray_cluster, tmp_path / "a", tmp_path / "out_a", "--seed", 4, "--format", "npz")
    T = np.load(tmp_path / "out_a" / "grasps.npz")["transforms"]
    # a fresh store and ledger, the same seed and batch: the same grasps, in the same order
    b = _grasps(capsys, ray_cluster, tmp_path / "b", tmp_path / "out_b", "--seed", 4, "--format", "npz")
    assert b["job_id"] != a["job_id"] and sorted(b["files"]) == ["npz"]
    np.testing.assert_array_equal(np.load(tmp_path / "out_b" / "grasps.npz")["transforms"], T)
    assert (b["simulated"], b["held"]) == (a["simulated"], a["held"])
    # another seed: other grasps
    c = _grasps(capsys, ray_cluster, tmp_path / "b", tmp_path / "out_c", "--seed", 5, "--format", "npz")
    assert not np.array_equal(np.load(tmp_path / "out_c" / "grasps.npz")["transforms"], T)
    assert c["state"] == "succeeded"


@pytest.mark.cluster
@pytest.mark.slow
def test_the_grasps_are_scored_against_a_reference(ray_cluster, tmp_path, capsys):
    from workers.chunk_task import run_chunk

    root = tmp_path / "store"
    store, ledger = ResultsStore(root), Ledger(str(root / LEDGER_NAME))
    box = resolve_object("builtin:box")
    register_object(ledger, store, box)
    ref, _ = submit_job(ledger, GridJobSpec(box.object_id, GridSpec(step=0.03, so3_level=0, chunk_size=2048), SimulationSpec()))
    while claimed := ledger.claim(16):
        for job_id, k, spec in claimed:
            ledger.commit_chunk(job_id, k, run_chunk(store.uri, job_id, spec, k))
    write_manifest(ledger, store, ref.job_id)
    ledger.mark_published(ref.job_id)
    ledger.close()
    res = _grasps(capsys, ray_cluster, root, tmp_path / "out")
    code, out, err = _cli(
        capsys,
        "score",
        "--reference",
        ref.job_id,
        "--grasps",
        res["files"]["npz"],
        "--store",
        root,
        "--ray-address",
        ray_cluster.address,
        "-q",
    )
    assert code == 0, err
    s = json.loads(out.strip().splitlines()[-1])["grasp_sets"][0]
    assert s["grasps"] == 20 and s["precision"] >= 0.8, s  # held grasps, simulated again under the reference's spec


@pytest.mark.parametrize(
    "args, reason",
    [
        (["--n", "0"], "n must be"),
        (["--n", "-5"], "n must be"),
        (["--budget-s", "0"], "budget_s must be > 0"),
        (["--budget-s", "-1"], "budget_s"),
        (["--batch", "0"], "batch must be"),
    ],
)
def test_bad_numbers_exit_2_naming_the_reason(args, reason, tmp_path, capsys):
    code, out, err = _cli(capsys, "grasps", "--object", "builtin:box", "--store", tmp_path, *args)
    assert code == 2 and reason in err and out == ""
    assert not (tmp_path / LEDGER_NAME).exists(), "nothing was submitted"


def test_an_object_without_feasible_grasps_exits_2_naming_the_candidates_tried(tmp_path, capsys):
    import trimesh

    ball = tmp_path / "ball.stl"
    trimesh.creation.icosphere(subdivisions=2, radius=0.07).export(ball)  # wider everywhere than the Panda opens
    code, _out, err = _cli(capsys, "grasps", "--object", ball, "--n", 10, "--search", 300, "--store", tmp_path / "s")
    assert code == 2 and "no feasible grasp for gripper 'franka_panda' after 300 candidates" in err
    ledger = Ledger(str(tmp_path / "s" / LEDGER_NAME))
    assert ledger.list_jobs(kind="grasps") == [], "nothing was queued"
    ledger.close()

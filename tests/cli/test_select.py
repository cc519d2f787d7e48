"""``graspgrid select`` on jobs of a real results store and ledger (chunks run by the worker's own ``run_chunk``
in this process, no Ray): the files it writes, and its error exits."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pyarrow.parquet as pq
import pytest

from cli.main import main
from graspgrid.geometry.grid import GridSpec
from graspgrid.io.results_store import ResultsStore
from graspgrid.job_spec import GridJobSpec
from graspgrid.objects.catalog import resolve_object
from graspgrid.scoring.metrics import mm_deg, rho_matrix
from graspgrid.simulation.spec import SimulationSpec
from scheduler.dispatch import write_manifest
from scheduler.jobs import register_object, submit_job
from scheduler.ledger import Ledger

GRID = GridSpec(step=0.02, so3_level=0, chunk_size=4096)  # builtin box: ~180 successful grasps


def run_job(ledger: Ledger, store: ResultsStore, object_id: str, simulation: dict | None) -> str:
    """Submit a job and run every chunk with the worker's run_chunk in this process; publish its manifest."""
    from workers.chunk_task import run_chunk

    job, _ = submit_job(
        ledger,
        GridJobSpec.from_request(
            object_id, step=GRID.step, so3_level=GRID.so3_level, chunk_size=GRID.chunk_size, gripper=GRID.gripper, simulation=simulation
        ),
    )
    while claimed := ledger.claim(16):
        for job_id, k, spec in claimed:
            m = run_chunk(store.uri, job_id, spec, k)
            ledger.commit_chunk(job_id, k, m)
    write_manifest(ledger, store, job.job_id)
    return job.job_id


@pytest.fixture(scope="module")
def jobs(tmp_path_factory):
    root = tmp_path_factory.mktemp("store")
    store, ledger = ResultsStore(root), Ledger(str(root / "ledger.sqlite"))
    box = resolve_object("builtin:box")
    register_object(ledger, store, box)
    out = {
        "root": root,
        "simulated": run_job(ledger, store, box.object_id, SimulationSpec().to_dict()),
        "filtered": run_job(ledger, store, box.object_id, None),
    }
    out["queued"] = submit_job(ledger, GridJobSpec(box.object_id, GridSpec(step=0.05, so3_level=0)))[0].job_id
    ledger.close()
    return out


def _select(capsys, jobs, job, *args):
    code = main(["select", "--job", jobs[job], "--store", str(jobs["root"]), *map(str, args)])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def test_select_writes_poses_h5_and_plot(jobs, tmp_path, capsys):
    out = tmp_path / "sel"
    code, stdout, err = _select(
        capsys, jobs, "simulated", "--robust-eps", "34mm", "--gamma", "0.05", "--n", "100", "--k", "5", "--out", out
    )
    assert code == 0, err
    s = json.loads(stdout.strip().splitlines()[-1])
    assert s["chosen"] == 5 and s["spread"] == 100 and s["spread_colliding"] > 0 and s["rest_probability"] > 0
    assert s["selection"]["robust_eps"] == pytest.approx(mm_deg(34)) and s["selection"]["support"] == "stable-pose"
    t = pq.read_table(s["poses"])
    assert t.num_rows == 5 and all(t.column("object_in_gripper").to_pylist())
    P = np.stack([t.column(f"position_{c}").to_numpy() for c in "xyz"], axis=1)
    Q = np.stack([t.column(f"quat_{c}").to_numpy() for c in "wxyz"], axis=1)
    D = rho_matrix(P, Q, P, Q)
    np.fill_diagonal(D, np.inf)
    np.testing.assert_allclose(t.column("rho_to_nearest_chosen").to_numpy(), D.min(axis=1), atol=1e-12)
    assert s["min_pairwise_rho"] == pytest.approx(D.min())
    with h5py.File(s["acronym"]) as f:
        assert f["grasps/transforms"].shape == (5, 4, 4)
        np.testing.assert_array_equal(f["grasps/grasp_ids"][()], t.column("grasp_id").to_numpy())
    assert open(s["plot"], "rb").read(8) == b"\x89PNG\r\n\x1a\n"
    # the same command again: the same grasps
    code, stdout2, _ = _select(capsys, jobs, "simulated", "--robust-eps", "34mm", "--gamma", "0.05", "--out", tmp_path / "again")
    assert code == 0
    again = pq.read_table(json.loads(stdout2.strip().splitlines()[-1])["poses"])
    assert again.column("grasp_id").to_pylist() == t.column("grasp_id").to_pylist()


@pytest.mark.parametrize(
    "job, args, message",
    [
        ("simulated", ["--robust-eps", "0.3", "--n", "3", "--k", "4"], "k = 4 chosen grasps is more than the n = 3"),
        ("simulated", ["--robust-eps", "0.3", "--support", "table"], "unknown support mode 'table'"),
        ("simulated", ["--robust-eps", "0.3", "--gamma", "1"], "is empty: lower gamma"),
        ("simulated", ["--robust-eps", "0.3", "--omega", "sideways"], "omega"),
        ("filtered", ["--robust-eps", "0.3"], "was not simulated"),
        ("queued", ["--robust-eps", "0.3"], "has not finished"),
    ],
)
def test_bad_input_exits_2_naming_the_problem(jobs, tmp_path, capsys, job, args, message):
    code, _, err = _select(capsys, jobs, job, *args, "--out", tmp_path / "x")
    assert code == 2 and message in err, err
    assert not (tmp_path / "x" / "selection.h5").exists()


def test_unknown_job(tmp_path, capsys, jobs):
    code = main(["select", "--job", "ef" * 16, "--store", str(jobs["root"]), "--robust-eps", "0.3", "--out", str(tmp_path / "x")])
    assert code == 2 and "unknown job" in capsys.readouterr().err

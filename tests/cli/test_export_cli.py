"""``graspgrid export``: jobs of a real results store and ledger (chunks run by the worker's own ``run_chunk``,
in this process, no Ray), exported, and the ACRONYM file re-simulated by ``graspgrid simulate --poses FILE.h5``
with identical labels; error exits."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pyarrow.parquet as pq
import pytest

from cli.main import main
from graspgrid.geometry.grid import GridSpec
from graspgrid.io.export import MOTION_FIELDS
from graspgrid.io.results_store import ResultsStore
from graspgrid.job_spec import GridJobSpec
from graspgrid.objects.catalog import resolve_object
from graspgrid.simulation.spec import SimulationSpec
from scheduler.dispatch import write_manifest
from scheduler.jobs import register_object, submit_job
from scheduler.ledger import Ledger

GRID = GridSpec(step=0.03, so3_level=0, chunk_size=1024)  # builtin box: a few hundred feasible poses in 5 chunks
CUSTOM_SIM = {**SimulationSpec().to_dict(), "grasp_force": 40.0, "friction": 0.8}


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
    assert ledger.get_job(job.job_id).state == "succeeded"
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
        "custom": run_job(ledger, store, box.object_id, CUSTOM_SIM),
    }
    out["queued"] = submit_job(ledger, GridJobSpec(box.object_id, GridSpec(step=0.05, so3_level=0)))[0].job_id
    ledger.close()
    return out


def _export(jobs, job, *args):
    return main(["export", "--job", jobs[job], "--store", str(jobs["root"]), *map(str, args)])


def test_acronym_round_trip_through_simulate(jobs, capsys):
    out = jobs["root"] / "exports" / "box.h5"  # under the store root: simulate finds objects/<id>.ply from it
    assert _export(jobs, "simulated", "--format", "acronym", "--out", out) == 0
    cap = capsys.readouterr()
    summary = json.loads(cap.out.strip().splitlines()[-1])
    progress = [line for line in cap.err.splitlines() if line.startswith("export: ")]
    assert len(progress) == summary["chunks"] > 1 and progress[-1].endswith(f"{summary['rows']:,} grasps")
    assert progress[-1].startswith(f"export: {summary['chunks']}/{summary['chunks']} chunks (100 %)")
    manifest = ResultsStore(jobs["root"]).read_manifest(jobs["simulated"])
    assert summary["rows"] == manifest["rows"] > 100 and summary["job_state"] == "succeeded" and summary["flex_alias"]

    labels = jobs["root"] / "resim.parquet"
    assert main(["simulate", "--poses", str(out), "--out", str(labels), "--threads", "2"]) == 0
    resim = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    t = pq.read_table(labels).to_pydict()
    with h5py.File(out, "r") as f:
        q = f["grasps/qualities/graspgrid_mujoco"]
        assert resim["sim_hash"] == f.attrs["simulation_spec_hash"] == SimulationSpec().content_hash()
        assert resim["object_id"] == f.attrs["object_id"] and resim["poses"] == summary["rows"]
        np.testing.assert_array_equal(np.asarray(t["object_in_gripper"], int), q["object_in_gripper"][()])
        for name in (*MOTION_FIELDS, "final_opening"):
            np.testing.assert_array_equal(np.asarray(t[name], float), q[name][()])
    assert 0 < resim["succeeded"] < resim["poses"]


def test_round_trip_of_a_non_default_spec_with_its_spec_attribute(jobs, capsys):
    """The file's simulation_spec attribute, given to simulate as --spec, reproduces the job's physics exactly."""
    out, spec, labels = (jobs["root"] / "exports" / n for n in ("custom.h5", "custom-spec.json", "custom.parquet"))
    assert _export(jobs, "custom", "--format", "acronym", "--out", out, "--max", 120, "--quiet") == 0
    capsys.readouterr()
    with h5py.File(out, "r") as f:
        spec.write_text(f.attrs["simulation_spec"])
        want_hash = f.attrs["simulation_spec_hash"]
        want = {n: f[f"grasps/qualities/graspgrid_mujoco/{n}"][()] for n in ("object_in_gripper", *MOTION_FIELDS)}
        assert f["object/friction"][()] == 0.8
    assert want_hash == SimulationSpec.from_dict(CUSTOM_SIM).content_hash() != SimulationSpec().content_hash()
    assert main(["simulate", "--poses", str(out), "--spec", str(spec), "--out", str(labels)]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["sim_hash"] == want_hash
    t = pq.read_table(labels).to_pydict()
    np.testing.assert_array_equal(np.asarray(t["object_in_gripper"], int), want["object_in_gripper"])
    for name in MOTION_FIELDS:
        np.testing.assert_array_equal(np.asarray(t[name], float), want[name])


def test_npz_subsample_and_quiet(jobs, tmp_path, capsys):
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    assert _export(jobs, "simulated", "--format", "npz", "--out", a, "--max", 50, "--seed", 3, "--quiet") == 0
    assert "export: " not in capsys.readouterr().err
    assert _export(jobs, "simulated", "--format", "npz", "--out", b, "--max", 50, "--seed", 3, "--quiet") == 0
    assert a.read_bytes() == b.read_bytes() and len(np.load(a)["ids"]) == 50
    g = tmp_path / "s.json"
    assert _export(jobs, "simulated", "--format", "graspgen", "--out", g, "--successes-only", "--quiet") == 0
    d = json.loads(g.read_text())
    assert all(d["grasps"]["object_in_gripper"]) and len(d["grasps"]["transforms"]) == d["graspgrid"]["successes"] > 0


def test_errors_exit_2_with_the_reason(jobs, tmp_path, capsys):
    out = tmp_path / "x.h5"
    assert _export(jobs, "simulated", "--format", "acronym", "--out", out, "--quiet") == 0
    capsys.readouterr()
    bogus = "f" * 32
    assert main(["export", "--job", bogus, "--store", str(jobs["root"]), "--format", "npz", "--out", str(tmp_path / "y")]) == 2
    assert f"unknown job '{bogus}'" in capsys.readouterr().err
    assert _export(jobs, "filtered", "--format", "npz", "--out", tmp_path / "f.npz", "--successes-only") == 2
    assert "was not simulated" in capsys.readouterr().err
    assert _export(jobs, "filtered", "--format", "npz", "--out", tmp_path / "f.npz") == 2
    assert "--include-unsimulated" in capsys.readouterr().err
    assert _export(jobs, "filtered", "--format", "npz", "--out", tmp_path / "f.npz", "--include-unsimulated") == 0
    assert (np.load(tmp_path / "f.npz")["labels"] == -1).all()
    assert _export(jobs, "queued", "--format", "npz", "--out", tmp_path / "q.npz") == 2
    assert "has not finished (queued)" in capsys.readouterr().err
    before = out.read_bytes()
    assert _export(jobs, "simulated", "--format", "acronym", "--out", out, "--max", 5) == 2
    assert "exists" in capsys.readouterr().err and out.read_bytes() == before
    assert _export(jobs, "simulated", "--format", "acronym", "--out", out, "--max", 5, "--force", "--quiet") == 0
    with h5py.File(out, "r") as f:
        assert f["grasps/transforms"].shape == (5, 4, 4)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.npz", "x.h5"]  # no temporaries, no torn files

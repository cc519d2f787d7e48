"""The grasp-job task in this process (no Ray): batches in order, state replayed from the stored batches, same files on a rerun."""

from __future__ import annotations

import io

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from graspgrid.io.poses_io import table_poses
from graspgrid.io.results_store import ResultsStore
from graspgrid.objects.catalog import resolve_object
from graspgrid.scoring.grasp_job import GraspJobSpec
from graspgrid.scoring.metrics import OMEGA_PAPER, rho
from scheduler.grasp_jobs import submit_grasp_job
from scheduler.jobs import register_object
from scheduler.ledger import Ledger
from workers import grasp_job_task
from workers.grasp_job_task import RESULT_FILES, run_batch_chunk


def test_batches_run_in_order_replay_gives_the_same_file_and_the_last_batch_writes_the_result(tmp_path):
    store, ledger = ResultsStore(tmp_path / "store"), Ledger(":memory:")
    box = resolve_object("builtin:box")
    register_object(ledger, store, box)
    job, _ = submit_grasp_job(ledger, store, GraspJobSpec(object_id=box.object_id, n=20, budget_s=600, batch=16, seed=3), obj=box)
    entries = []
    while claimed := ledger.claim(16):
        assert len(claimed) == 1, "one batch at a time"
        job_id, k, spec = claimed[0]
        m = run_batch_chunk(store.uri, job_id, spec, k, ledger.committed(job_id))
        if k == 1:
            # batch 1 again in a worker that never saw the job (a restarted controller resubmits it): the sampler
            # state is replayed from batch 0's stored poses and labels, and the file is the same, byte for byte
            grasp_job_task._STATES.clear()
            again = run_batch_chunk(store.uri, job_id, spec, k, ledger.committed(job_id))
            assert again["replayed"] and not m["replayed"]
            assert (again["sha256"], again["sim_succeeded"]) == (m["sha256"], m["sim_succeeded"])
        assert ledger.commit_chunk(job_id, k, m)
        entries.append(m)
    assert len(entries) >= 2, "20 held grasps take more than one batch of 16"
    j = ledger.get_job(job.job_id)
    final = entries[-1]
    assert j.state == "succeeded" and final["final"] and final["stop"] == "held"
    assert j.num_chunks == j.chunks_done == len(entries) and not any(e["final"] for e in entries[:-1])
    assert final["held_total"] == j.sim_succeeded >= 20 and j.simulated == sum(e["rows"] for e in entries) <= 16 * len(entries)

    # the result: 20 distinct held grasps, each one of the simulated poses that held
    held_t, held_q = [], []
    for e in entries:
        table = pq.read_table(pa.BufferReader(store.read_chunk_bytes(job.job_id, e["relpath"])))
        t, q = table_poses(table)
        ok = table.column("object_in_gripper").to_numpy(zero_copy_only=False).astype(bool)
        held_t.append(t[ok])
        held_q.append(q[ok])
    H_t, H_q = np.concatenate(held_t), np.concatenate(held_q)
    chosen = pq.read_table(pa.BufferReader(store.read_eval_file(job.job_id, "grasps.parquet")))
    t, q = table_poses(chosen)
    assert len(t) == 20
    for i in range(len(t)):
        assert rho(H_t, H_q, t[i], q[i], omega=OMEGA_PAPER).min() < 1e-9
    d = rho(t[:, None], q[:, None], t[None], q[None], omega=OMEGA_PAPER)
    assert d[~np.eye(len(t), dtype=bool)].min() > 0, "no grasp twice"
    npz = np.load(io.BytesIO(store.read_eval_file(job.job_id, "grasps.npz")))
    assert npz["transforms"].shape == (20, 4, 4) and set(npz["labels"].tolist()) == {1}
    np.testing.assert_allclose(npz["transforms"][:, :3, 3], t)
    for name in RESULT_FILES:
        assert store.read_eval_file(job.job_id, name), name

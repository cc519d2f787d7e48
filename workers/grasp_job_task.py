"""Ray task of a grasp job: one batch of the adaptive sampler (= one chunk), and at the end the job's result.

A grasp job (:mod:`scheduler.grasp_jobs`, :mod:`graspgrid.scoring.grasp_job`) is *sequential*: the
ledger dispatches chunk k only once chunks 0 … k−1 are committed, and passes their manifest
entries. :func:`run_batch_chunk`

1. rebuilds the sampler's state after batches < k: from this process's cache when it ran batch
   k−1 of the job itself, else by :func:`~graspgrid.scoring.grasp_job.replay` of the committed
   batch files (their stored poses and labels; deterministic, checked pose for pose);
2. proposes, simulates and observes batch k, and stores it as
   ``jobs/<id>/dataset/object_id=<id>/chunk-<k>.parquet`` (the chunk schema with ``grasp_id = -1``
   and the simulation columns; no timings in the file, so a rerun writes the same bytes);
3. applies the stop rule (n held, the CPU-second budget, ``max_sims``, nothing left to propose).
   When it stops, it also writes the result: up to n held grasps chosen by farthest-point
   sampling under ρ among every batch's held ones, as ``jobs/<id>/evaluation/grasps.parquet``
   (chunk schema) and the grid jobs' exports ``grasps.h5`` (ACRONYM), ``grasps.json`` (GraspGen),
   ``grasps.npz``, plus ``summary.json``; the manifest entry says ``"final": true``, which ends
   the job in the ledger.

CPU-seconds (process time of this task: state replay, reading, proposing, simulating, observing)
go in the manifest entry, not the file; the job's budget is their sum.
"""

from __future__ import annotations

import json
import os
import tempfile
import threading
import time
from collections import OrderedDict

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import ray

from graspgrid.errors import ChunkFileError
from graspgrid.io.object_store import load_stored_object
from graspgrid.io.poses_io import sample_table, table_poses
from graspgrid.io.results_store import ChunkManifest, open_results_store
from graspgrid.scoring.grasp_job import GraspJobSpec, new_sampler, replay, run_batch, select_diverse, stop_reason

from .cache import ProcessCache

CONTEXTS: ProcessCache[dict] = ProcessCache(2, close=lambda ctx: ctx["simulator"].close())
RESULT_FILES = ("grasps.parquet", "grasps.h5", "grasps.json", "grasps.npz", "summary.json")
_STATES: OrderedDict[str, tuple[int, object]] = OrderedDict()  # job id -> (next batch, sampler after the batches before it)
_STATES_LOCK = threading.Lock()
MAX_STATES = 4


def batch_relpath(object_id: str, k: int) -> str:
    return f"object_id={object_id}/chunk-{int(k):08d}.parquet"


def _context(store, job: GraspJobSpec) -> dict:
    """Cached {obj, filter, simulator, gripper} of (object, gripper, simulation spec) in this worker process."""
    from graspgrid.simulation.spec import SimulationSpec

    gripper = job.gripper_description(store.grippers)
    sim_spec = SimulationSpec.from_dict(job.simulation)

    def build() -> dict:
        from graspgrid.filtering import make_filter
        from graspgrid.simulation.rollout import GraspSimulator

        obj = load_stored_object(store, job.object_id)
        return {
            "obj": obj,
            "filter": make_filter(obj, gripper, poses="scattered"),
            "simulator": GraspSimulator(obj, sim_spec, gripper=gripper),
            "gripper": gripper,
        }

    return CONTEXTS.get((job.object_id, gripper.content_hash(), sim_spec.content_hash()), build)


def _take_state(job_id: str, k: int):
    with _STATES_LOCK:
        entry = _STATES.pop(job_id, None)  # taken out while in use: a failed batch leaves no half-updated state behind
    return entry[1] if entry is not None and entry[0] == k else None


def _keep_state(job_id: str, k: int, sampler) -> None:
    with _STATES_LOCK:
        _STATES[job_id] = (k, sampler)
        while len(_STATES) > MAX_STATES:
            _STATES.popitem(last=False)


def _read_batch(store, job_id: str, m: dict) -> pa.Table:
    return pq.read_table(pa.BufferReader(store.read_chunk_bytes(job_id, m["relpath"])))


def _stored_poses(table: pa.Table) -> tuple[np.ndarray, np.ndarray]:
    """The batch's poses bit for bit as proposed (``table_poses`` renormalises quaternions: replay compares exactly)."""
    from graspgrid.io.poses_io import POS_COLS, QUAT_COLS

    def cols(names):
        return np.stack([table.column(c).to_numpy(zero_copy_only=False) for c in names], axis=1).astype(np.float64).reshape(-1, len(names))

    return cols(POS_COLS), cols(QUAT_COLS)


def _labels(table: pa.Table) -> np.ndarray:
    if not len(table):
        return np.zeros(0, bool)
    return table.column("object_in_gripper").to_numpy(zero_copy_only=False).astype(bool)


def run_batch_chunk(store_uri: str, job_id: str, spec: GraspJobSpec | dict, k: int, committed: list[dict]) -> dict:
    """Run batch ``k`` of grasp job ``job_id`` given the manifest entries of the committed batches; its manifest entry."""
    t0, c0 = time.perf_counter(), time.process_time()
    store = open_results_store(store_uri)
    job = GraspJobSpec.from_dict(spec)
    parts = sorted((m for m in committed if m["chunk"] < k), key=lambda m: m["chunk"])
    if [m["chunk"] for m in parts] != list(range(k)):
        raise ChunkFileError(f"grasp job {job_id}: batch {k} needs batches 0..{k - 1} committed, got {[m['chunk'] for m in parts]}")
    if any(m.get("final") for m in parts):
        raise ChunkFileError(f"grasp job {job_id} already ended at batch {next(m['chunk'] for m in parts if m.get('final'))}")
    if not 0 <= k < job.num_batches:
        raise ChunkFileError(f"grasp job {job_id} has no batch {k} (at most {job.num_batches})")
    attempt = store.mark_attempt(job_id, k)
    ctx = _context(store, job)
    tables: list[pa.Table] | None = None
    sampler = _take_state(job_id, k)
    replayed = sampler is None
    if sampler is None:  # another process ran the earlier batches (or this one restarted): replay them
        tables = [_read_batch(store, job_id, m) for m in parts]
        sampler = new_sampler(ctx["obj"], ctx["gripper"], job)
        replay(sampler, ctx["filter"], job, [(*_stored_poses(t), _labels(t)) for t in tables])
    b = run_batch(sampler, ctx["filter"], ctx["simulator"], job, k)
    meta = {
        "grasp_job": job_id,
        "batch": k,
        "sampler": "adaptive",
        "params": dict(job.params),
        "seed": job.seed,
        "batch_size": job.batch,
        "spec_hash": job.content_hash(),
        "object_id": job.object_id,
        "gripper": job.gripper,
        "candidates": b.candidates,
        "local_rows": np.flatnonzero(b.local).tolist(),
        "simulation": job.simulation,
    }
    table = sample_table(b.positions, b.quats, meta, b.sim_columns)
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, compression="zstd")
    stored = store.write_chunk_bytes(job_id, batch_relpath(job.object_id, k), sink.getvalue().to_pybytes(), k)
    sims, held = len(b.positions), int(b.success.sum())
    held_total = sum(int(m.get("sim_succeeded", 0)) for m in parts) + held
    sims_total = sum(int(m.get("simulated", 0)) for m in parts) + sims
    cpu = time.process_time() - c0
    cpu_total = sum(float(m.get("cpu_seconds", 0.0)) for m in parts) + cpu
    reason = stop_reason(job, k, held_total, cpu_total, sims)
    result = None
    if reason is not None:
        if tables is None:
            tables = [_read_batch(store, job_id, m) for m in parts]
        result = write_result(store, job_id, job, ctx, [*tables, table], reason, cpu_total)
    else:
        _keep_state(job_id, k + 1, sampler)
    return ChunkManifest.of(
        k,
        stored,
        rows=sims,
        poses=sims,
        counts={"feasible": sims},
        attempt=attempt,
        simulated=sims,
        sim_succeeded=held,
        candidates=b.candidates,
        held_total=held_total,
        sims_total=sims_total,
        cpu_seconds=round(cpu, 6),
        cpu_total=round(cpu_total, 6),
        replayed=replayed,
        final=reason is not None,
        stop=reason,
        result=result,
        pid=os.getpid(),
        seconds=round(time.perf_counter() - t0, 6),
    ).to_dict()


def write_result(store, job_id: str, job: GraspJobSpec, ctx: dict, tables: list[pa.Table], reason: str, cpu_total: float) -> dict:
    """Choose up to n diverse held grasps of all batches; store them and their exports (RESULT_FILES); the summary."""
    import pyarrow.fs as pafs

    from graspgrid.io.export import FORMATS, ExportObject, chunk_dataset, export_grasps

    every = pa.concat_tables([t.replace_schema_metadata(None) for t in tables])
    t, q = table_poses(every)
    ok = _labels(every)
    rows = select_diverse(t, q, ok, job.n, omega=job.omega)
    chosen = every.take(pa.array(rows, pa.int64())).replace_schema_metadata(
        {
            b"graspgrid.sampler": json.dumps(
                {"grasp_job": job_id, "spec_hash": job.content_hash(), "selection": "farthest-point rho"}
            ).encode(),
            b"graspgrid.units": b'"m, rad; quaternions w,x,y,z; hand pose (ACRONYM frame) in the object frame"',
        }
    )
    summary = {
        "grasp_job": job_id,
        "stop": reason,
        "n": job.n,
        "grasps": len(rows),
        "held": int(ok.sum()),
        "simulated": len(ok),
        "batches": len(tables),
        "cpu_seconds": round(cpu_total, 3),
        "budget_s": job.budget_s,
        "precision": round(float(ok.mean()), 6) if len(ok) else None,
        "files": list(RESULT_FILES),
    }
    with tempfile.TemporaryDirectory(prefix="graspgrid-grasps-") as d:
        src = os.path.join(d, "grasps.parquet")
        pq.write_table(chosen, src)
        with open(src, "rb") as fh:
            store.write_eval_file(job_id, "grasps.parquet", fh.read())
        obj = ExportObject.from_object(ctx["obj"], job.simulation)
        for fmt, suffix in FORMATS.items():
            out = os.path.join(d, "export" + suffix)
            export_grasps(
                chunk_dataset(pafs.LocalFileSystem(), [src]),
                fmt,
                out,
                obj,
                simulation_spec=job.simulation,
                grid_spec=job.grid_spec(),
                job_id=job_id,
                grippers=store.grippers,
            )
            with open(out, "rb") as fh:
                store.write_eval_file(job_id, "grasps" + suffix, fh.read())
    store.write_eval_file(job_id, "summary.json", json.dumps(summary, sort_keys=True, indent=1).encode())
    return summary


batch_task = ray.remote(num_cpus=1)(run_batch_chunk)

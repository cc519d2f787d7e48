"""Ray tasks of an evaluation job: draw (and simulate) one chunk of samples; score them all at the end.

An evaluation job (see :mod:`scheduler.evaluations`) has ``num_sample_chunks`` sample
chunks and one final chunk, which the ledger holds back until every sample chunk is
committed (a *gated* job). Both tasks are thin adapters around
:mod:`graspgrid.scoring.evaluation`:

* :func:`run_sample_chunk` — chunk k: :func:`graspgrid.scoring.evaluation.draw_sample_chunk`
  from stream (seed, k), simulated with the reference's simulation spec when asked,
  stored as ``jobs/<id>/dataset/object_id=<id>/chunk-<k>.parquet`` (the chunk schema
  with ``grasp_id = -1``; the simulation columns filled when simulated). Same chunk,
  same file: a rerun replaces it byte for byte.
* :func:`run_final` — reads the reference job's chunks (through its manifest) and the
  committed sample chunks (the list the controller passes, from its ledger), computes
  :func:`graspgrid.scoring.evaluation.coverage_curves` and stores ``evaluation/curves.json``,
  ``evaluation/coverage.png`` (Fig. 4 style) and ``evaluation/missed.parquet`` (the
  reference grasps farthest from the samples, a pose table with their distance ρ [rad]).

Both take the job's :class:`~graspgrid.scoring.evaluation_spec.EvaluationJobSpec` (or the ledger's
stored dict of it); the sampler, its parameters and the gripper come from its evaluation
spec, found by the results store's resolver (``store.grippers``). Each worker process caches the object, its feasibility filter and simulator per
(object, gripper, simulation spec), like :mod:`workers.chunk_task`.
"""

from __future__ import annotations

import json
import os
import tempfile
import time

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import ray

from graspgrid.errors import ChunkFileError
from graspgrid.io.chunkio import read_chunk
from graspgrid.io.object_store import load_stored_object
from graspgrid.io.poses_io import sample_table, table_poses
from graspgrid.io.results_store import ChunkManifest, open_results_store
from graspgrid.scoring.evaluation import SampleChunk
from graspgrid.scoring.evaluation_spec import EvaluationJobSpec

from .cache import ProcessCache

CONTEXTS: ProcessCache[dict] = ProcessCache(2, close=lambda ctx: ctx["simulator"].close() if ctx["simulator"] is not None else None)


def _context(store, job: EvaluationJobSpec) -> dict:
    """Cached {obj, filter, simulator} of (object, gripper, simulation spec) in this worker process."""

    def build() -> dict:
        from graspgrid.filtering import make_filter

        obj = load_stored_object(store, job.object_id)
        sim = None
        if job.simulation is not None:
            from graspgrid.simulation.rollout import GraspSimulator

            sim = GraspSimulator(obj, job.simulation, gripper=gripper)
        feasibility = make_filter(obj, gripper, poses="scattered")
        return {"obj": obj, "filter": feasibility, "simulator": sim, "gripper": gripper}

    gripper = job.evaluation.gripper_description(store.grippers)  # checked against the spec's gripper_hash
    sim_key = "none" if job.simulation is None else job.simulation.content_hash()
    return CONTEXTS.get((job.object_id, gripper.content_hash(), sim_key), build)  # the geometry, not just its name


def sample_relpath(object_id: str, k: int) -> str:
    return f"object_id={object_id}/chunk-{int(k):08d}.parquet"


def run_sample_chunk(store_uri: str, job_id: str, spec: EvaluationJobSpec | dict, k: int) -> dict:
    """Draw, simulate and store sample chunk ``k`` of evaluation ``job_id``; returns its manifest entry.

    ``spec`` : the job's spec (an EvaluationJobSpec, or the ledger's stored dict of it).
    """
    from graspgrid.scoring.evaluation import draw_sample_chunk

    t0 = time.perf_counter()
    store = open_results_store(store_uri)  # its resolver (store.grippers) finds an uploaded gripper the spec names
    job = EvaluationJobSpec.from_dict(spec)
    ev = job.evaluation
    if not 0 <= k < job.num_sample_chunks:
        raise ChunkFileError(f"evaluation {job_id} has no sample chunk {k}")
    attempt = store.mark_attempt(job_id, k)
    ctx = _context(store, job)
    part = draw_sample_chunk(ctx["obj"], ev, k, feasibility=ctx["filter"], simulator=ctx["simulator"], gripper=ctx["gripper"])
    n = len(part.positions)
    meta = {
        "evaluation": job_id,
        "sampler": ev.sampler,
        "params": dict(ev.params),
        "seed": ev.seed,
        "chunk": k,
        "first_sample": k * ev.chunk_samples,
        "n": n,
        "attempts": part.attempts,
        "object_id": job.object_id,
        "gripper": ev.gripper,
        "spec_hash": ev.content_hash(),
        "simulation": None if job.simulation is None else job.simulation.to_dict(),
    }
    # no CPU times in the file (they go to the manifest): a rerun must write the same bytes
    table = sample_table(part.positions, part.quats, meta, part.sim_columns)
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, compression="zstd")
    stored = store.write_chunk_bytes(job_id, sample_relpath(job.object_id, k), sink.getvalue().to_pybytes(), k)
    succeeded = int(part.success.sum()) if part.success is not None else 0
    return ChunkManifest.of(
        k,
        stored,
        rows=n,
        poses=n,
        counts={"feasible": n},
        attempt=attempt,
        simulated=n if part.success is not None else 0,
        sim_succeeded=succeeded,
        attempts_drawn=int(part.attempts),
        cpu_seconds=round(part.cpu_seconds, 6),
        sampling_cpu_seconds=round(part.sampling_cpu_seconds, 6),
        pid=os.getpid(),
        seconds=round(time.perf_counter() - t0, 6),
    ).to_dict()


def load_reference_from_store(store, reference_job_id: str):
    """The successful grid grasps of a finished grid job, read through its manifest from the store."""
    from graspgrid.scoring.reference import reference_from_chunks

    try:
        manifest = store.read_manifest(reference_job_id)
    except FileNotFoundError:
        raise ChunkFileError(f"reference job {reference_job_id} has no manifest in {store.display_uri}") from None

    def chunks():
        for c in manifest["chunks"]:
            data = store.read_chunk_bytes(reference_job_id, c["relpath"])
            table, meta = read_chunk(pa.BufferReader(data))
            yield c["relpath"], table, meta

    return reference_from_chunks(chunks(), f"reference job {reference_job_id}")


def run_final(store_uri: str, job_id: str, spec: EvaluationJobSpec | dict, k: int, committed: list[dict]) -> dict:
    """Score the committed sample chunks against the reference; store curves, plot and missed grasps."""
    from graspgrid.scoring.evaluation import coverage_curves, json_safe, plot_curves, sampler_label

    t0, c0 = time.perf_counter(), time.process_time()
    store = open_results_store(store_uri)  # its resolver (store.grippers) finds an uploaded gripper the spec names
    job = EvaluationJobSpec.from_dict(spec)
    attempt = store.mark_attempt(job_id, k)
    parts = sorted((m for m in committed if m["chunk"] != k), key=lambda m: m["chunk"])
    if [m["chunk"] for m in parts] != list(range(job.num_sample_chunks)):
        raise ChunkFileError(f"evaluation {job_id}: sample chunks {[m['chunk'] for m in parts]} are not all committed")
    chunks = []
    for m in parts:
        table = pq.read_table(pa.BufferReader(store.read_chunk_bytes(job_id, m["relpath"])))
        p, q = table_poses(table)
        success = None
        if job.simulation is not None:
            success = table.column("object_in_gripper").to_numpy(zero_copy_only=False).astype(bool)
        chunks.append(
            SampleChunk(
                positions=p,
                quats=q,
                attempts=m["attempts_drawn"],
                cpu_seconds=m["cpu_seconds"],
                sampling_cpu_seconds=m["sampling_cpu_seconds"],
                success=success,
            )
        )
    ref = load_reference_from_store(store, job.reference_job_id)
    ev = coverage_curves(ref, chunks, job.evaluation, workers=1)
    result = {
        **ev.to_dict(),
        "evaluation_id": job_id,
        "reference_job_id": job.reference_job_id,
        "object_id": job.object_id,
        "label": sampler_label(ev.sampler, ev.params, ev.param_labels),
        "simulated": job.simulation is not None,
        "spec": job.evaluation.to_dict(),
        "chunks": [
            {
                "chunk": m["chunk"],
                "samples": m["rows"],
                "attempts": m["attempts_drawn"],
                "cpu_seconds": m["cpu_seconds"],
                "sampling_cpu_seconds": m["sampling_cpu_seconds"],
            }
            for m in parts
        ],
    }
    curves = store.write_eval_file(job_id, "curves.json", json.dumps(result, sort_keys=True, indent=1).encode())
    with tempfile.TemporaryDirectory(prefix="graspgrid-eval-") as d:
        png = os.path.join(d, "coverage.png")
        plot_curves([ev], png, title=f"{result['label']} vs reference {job.reference_job_id[:8]}")
        with open(png, "rb") as fh:
            store.write_eval_file(job_id, "coverage.png", fh.read())
    store.write_eval_file(job_id, "missed.parquet", missed_table_bytes(ev.missed, job.evaluation.omega))
    final = {e: v[-1] for e, v in ev.coverage.items()} if ev.checkpoints else {}
    return ChunkManifest.of(
        k,
        curves,
        rows=0,
        poses=0,
        counts={},
        attempt=attempt,
        kind="final",
        summary=json_safe(
            {
                "cov1": final,
                "samples": int(len(ev.positions)),
                "references": ev.references,
                "precision": ev.precision[-1] if ev.precision else None,
                "grid_precision": ev.grid_precision[-1] if ev.grid_precision else None,
                "robust_coverage": {e: v[-1] for e, v in ev.robust_coverage.items()} if ev.robust_coverage else None,
                "cpu_seconds": ev.cpu_seconds[-1] if ev.cpu_seconds else 0.0,
            }
        ),
        cpu_seconds=round(time.process_time() - c0, 6),
        pid=os.getpid(),
        seconds=round(time.perf_counter() - t0, 6),
    ).to_dict()


def missed_table_bytes(missed: list[dict], omega: float) -> bytes:
    """The missed grasps as Parquet: rank, reference_index, distance [rad of ρ under ``omega`` rad/m], pose columns (m; w,x,y,z)."""
    P = np.array([m["position"] for m in missed], np.float64).reshape(-1, 3)
    Q = np.array([m["quat"] for m in missed], np.float64).reshape(-1, 4)
    cols = {
        "rank": pa.array(np.arange(len(missed)), pa.int64()),
        "reference_index": pa.array([m["index"] for m in missed], pa.int64()),
        "distance": pa.array([m["distance"] for m in missed], pa.float64()),
    }
    for i, c in enumerate(("position_x", "position_y", "position_z")):
        cols[c] = pa.array(P[:, i], pa.float64())
    for i, c in enumerate(("quat_w", "quat_x", "quat_y", "quat_z")):
        cols[c] = pa.array(Q[:, i], pa.float64())
    units = f"distance: rho [rad] = omega |dt| + arccos|<q,q'>|, omega = {omega!r} rad/m; m; quaternions w,x,y,z; ACRONYM hand frame"
    table = pa.table(cols).replace_schema_metadata(
        {b"graspgrid.units": json.dumps(units).encode(), b"graspgrid.omega": repr(omega).encode()}
    )
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    return sink.getvalue().to_pybytes()


sample_chunk_task = ray.remote(num_cpus=1)(run_sample_chunk)
final_task = ray.remote(num_cpus=1)(run_final)

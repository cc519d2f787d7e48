"""Ray tasks of a benchmark job: check (and simulate) one chunk of a grasp set; score the whole set at the end.

A benchmark job (:mod:`scheduler.benchmarks`) has ``num_grasp_chunks`` grasp chunks and one gated final
chunk. Both tasks are thin adapters around :mod:`graspgrid.scoring.grasp_set_score`:

* :func:`run_grasp_chunk` — chunk k: grasps [k·c, (k+1)·c) of the stored set, filtered with the reference
  gripper's scattered-pose filter and, when the reference was simulated, the feasible ones simulated with its
  simulation spec; stored as ``jobs/<id>/dataset/object_id=<id>/chunk-<k>.parquet`` (the chunk schema, every
  grasp a row, ``grasp_id`` its index in the set). No timings in the file: a rerun writes the same bytes.
* :func:`run_final` — reads the committed chunks (the list the controller passes) and the reference job's
  chunks, scores the set (:func:`~graspgrid.scoring.grasp_set_score.score_grasp_set`) and stores
  ``evaluation/score.json``, ``evaluation/coverage.png`` (coverage and precision vs number of grasps) and
  ``evaluation/missed.parquet``.

Each worker process caches the object, its filter and simulator per (object, gripper, simulation spec).
"""

from __future__ import annotations

import json
import os
import tempfile
import time

import pyarrow as pa
import pyarrow.parquet as pq
import ray

from graspgrid.errors import ChunkFileError
from graspgrid.io.grasp_set_store import load_grasp_set
from graspgrid.io.object_store import load_stored_object
from graspgrid.io.results_store import ChunkManifest, open_results_store
from graspgrid.scoring.benchmark_spec import BenchmarkJobSpec

from .cache import ProcessCache
from .eval_task import load_reference_from_store, missed_table_bytes, sample_relpath

CONTEXTS: ProcessCache[dict] = ProcessCache(2, close=lambda ctx: ctx["simulator"].close() if ctx["simulator"] is not None else None)


def _context(store, job: BenchmarkJobSpec) -> dict:
    """Cached {filter, simulator} of (object, gripper, simulation spec) in this worker process."""

    def build() -> dict:
        from graspgrid.filtering import make_filter

        obj = load_stored_object(store, job.object_id)
        sim = None
        if job.simulation is not None:
            from graspgrid.simulation.rollout import GraspSimulator

            sim = GraspSimulator(obj, job.simulation, gripper=gripper)
        return {"filter": make_filter(obj, gripper, poses="scattered"), "simulator": sim}

    gripper = job.grid.gripper_description(store.grippers)  # the reference's gripper, checked against its hash
    sim_key = "none" if job.simulation is None else job.simulation.content_hash()
    return CONTEXTS.get((job.object_id, gripper.content_hash(), sim_key), build)


def run_grasp_chunk(store_uri: str, job_id: str, spec: BenchmarkJobSpec | dict, k: int) -> dict:
    """Check, simulate and store grasp chunk ``k`` of benchmark ``job_id``; returns its manifest entry."""
    from graspgrid.scoring.grasp_set_score import check_grasp_chunk, grasp_chunk_table

    t0 = time.perf_counter()
    store = open_results_store(store_uri)
    job = BenchmarkJobSpec.from_dict(spec)
    b = job.benchmark
    if not 0 <= k < job.num_grasp_chunks:
        raise ChunkFileError(f"benchmark {job_id} has no grasp chunk {k}")
    attempt = store.mark_attempt(job_id, k)
    start, stop = b.chunk_range(k)
    _meta, poses, _scores = load_grasp_set(store, b.grasp_set)
    ctx = _context(store, job)
    part = check_grasp_chunk(poses[start:stop], feasibility=ctx["filter"], simulator=ctx["simulator"])
    meta = {
        "benchmark": job_id,
        "grasp_set": b.grasp_set,
        "chunk": k,
        "first_grasp": start,
        "n": stop - start,
        "object_id": job.object_id,
        "gripper": b.gripper,
        "spec_hash": b.content_hash(),
        "simulation": None if job.simulation is None else job.simulation.to_dict(),
    }
    sink = pa.BufferOutputStream()
    pq.write_table(grasp_chunk_table(part, start, meta), sink, compression="zstd")
    stored = store.write_chunk_bytes(job_id, sample_relpath(job.object_id, k), sink.getvalue().to_pybytes(), k)
    counts = {name: int((part.outcomes == i).sum()) for i, name in enumerate(("feasible", "empty", "collision"))}
    feasible = counts["feasible"]
    return ChunkManifest.of(
        k,
        stored,
        rows=stop - start,
        poses=stop - start,
        counts=counts,
        attempt=attempt,
        simulated=feasible if part.success is not None else 0,
        sim_succeeded=int(part.success.sum()) if part.success is not None else 0,
        cpu_seconds=round(part.cpu_seconds, 6),
        filter_cpu_seconds=round(part.filter_cpu_seconds, 6),
        pid=os.getpid(),
        seconds=round(time.perf_counter() - t0, 6),
    ).to_dict()


def run_final(store_uri: str, job_id: str, spec: BenchmarkJobSpec | dict, k: int, committed: list[dict]) -> dict:
    """Score the committed grasp chunks against the reference; store score.json, the plot and the missed grasps."""
    import numpy as np

    from graspgrid.scoring.grasp_set_plot import plot_grasp_set
    from graspgrid.scoring.grasp_set_score import chunk_from_table, score_grasp_set

    t0, c0 = time.perf_counter(), time.process_time()
    store = open_results_store(store_uri)
    job = BenchmarkJobSpec.from_dict(spec)
    attempt = store.mark_attempt(job_id, k)
    parts = sorted((m for m in committed if m["chunk"] != k), key=lambda m: m["chunk"])
    if [m["chunk"] for m in parts] != list(range(job.num_grasp_chunks)):
        raise ChunkFileError(f"benchmark {job_id}: grasp chunks {[m['chunk'] for m in parts]} are not all committed")
    cols: list[list] = [[], [], [], []]
    for m in parts:
        table = pq.read_table(pa.BufferReader(store.read_chunk_bytes(job_id, m["relpath"])))
        for acc, v in zip(cols, chunk_from_table(table, job.simulation is not None)):
            acc.append(v)
    meta, _poses, scores = load_grasp_set(store, job.benchmark.grasp_set)
    ref = load_reference_from_store(store, job.reference_job_id)
    success = np.concatenate(cols[3]) if job.simulation is not None else None
    cpu = sum(m["cpu_seconds"] for m in parts)
    res = score_grasp_set(
        ref, *(np.concatenate(c) for c in cols[:3]), success, job.benchmark, scores=scores, cpu_seconds=cpu, workers=1
    ).to_dict()
    label = job.benchmark.name or meta.get("name") or job.benchmark.grasp_set
    result = {
        **res,
        "benchmark_id": job_id,
        "reference_job_id": job.reference_job_id,
        "object_id": job.object_id,
        "grasp_set": job.benchmark.grasp_set,
        "format": meta.get("format"),
        "label": label,
        "spec": job.benchmark.to_dict(),
    }
    score = store.write_eval_file(job_id, "score.json", json.dumps(result, sort_keys=True, indent=1).encode())
    with tempfile.TemporaryDirectory(prefix="graspgrid-bench-") as d:
        png = os.path.join(d, "coverage.png")
        plot_grasp_set([result], png, title=f"{label} vs reference {job.reference_job_id[:8]}")
        with open(png, "rb") as fh:
            store.write_eval_file(job_id, "coverage.png", fh.read())
    store.write_eval_file(job_id, "missed.parquet", missed_table_bytes(result["missed"], job.benchmark.omega))
    summary_keys = ("grasps", "feasible", "feasible_share", "succeeded", "precision", "cov1", "cov2", "cov3", "robust_cov1", "cpu_seconds")
    return ChunkManifest.of(
        k,
        score,
        rows=0,
        poses=0,
        counts={},
        attempt=attempt,
        kind="final",
        summary={key: result[key] for key in summary_keys},
        cpu_seconds=round(time.process_time() - c0, 6),
        pid=os.getpid(),
        seconds=round(time.perf_counter() - t0, 6),
    ).to_dict()


grasp_chunk_task = ray.remote(num_cpus=1)(run_grasp_chunk)
final_task = ray.remote(num_cpus=1)(run_final)

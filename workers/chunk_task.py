"""The Ray task that processes one chunk: filter (+ simulate) and store its Parquet file.

Objects reach workers through the results store: the controller saves each
object's processed geometry under ``objects/<id>.ply`` and workers load it by id.
Each worker process keeps a small LRU cache of
:class:`graspgrid.pipeline.ChunkProcessor` s keyed by (object id, grid hash,
simulation hash, include_rejected), so the collision model (FCL BVH, KD-tree),
the grid plan and, when simulating, the compiled MuJoCo model are built once per
object per worker, not once per chunk. Ray reuses worker processes between
tasks, so the cache pays across the chunks of a job.

The task returns only a small manifest (counts, timings, path, checksum) — never
pose data. It is idempotent: the chunk's file path is a function of the job and
chunk, and a rerun replaces it.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import ray

from graspgrid.io.object_store import load_stored_object
from graspgrid.io.results_store import ChunkManifest, ResultsStore, open_results_store
from graspgrid.job_spec import GridJobSpec
from graspgrid.pipeline import ChunkProcessor

from .cache import ProcessCache

CACHE_SIZE = 4  # processors per worker process (each holds one object's BVH + grid plan)

PROCESSORS: ProcessCache[ChunkProcessor] = ProcessCache(CACHE_SIZE, close=lambda p: p.close())
_scratch: str | None = None


def get_processor(store: ResultsStore, spec: GridJobSpec) -> ChunkProcessor:
    """The cached processor for the job's (object, grid, simulation, include_rejected), built on first use in this process."""
    key = (spec.object_id, spec.grid.content_hash(), spec.simulation_hash(), spec.include_rejected)

    def build() -> ChunkProcessor:
        # Validated again here, from its stored form: a pickled spec skips validation, and the gripper_hash
        # must match the gripper this worker resolves from its store (a node with other gripper files refuses).
        checked = GridJobSpec.from_dict(spec.to_dict())
        obj = load_stored_object(store, checked.object_id)
        return ChunkProcessor(
            obj, checked.grid, include_rejected=checked.include_rejected, sim_spec=checked.simulation, grippers=store.grippers
        )

    return PROCESSORS.get(key, build)


def run_chunk(store_uri: str, job_id: str, spec: GridJobSpec, k: int) -> dict:
    """Process chunk ``k`` of the job ``spec`` and store its file; returns the chunk's manifest entry.

    ``spec`` is the job's typed spec, passed whole (a stored dict is read with :meth:`GridJobSpec.from_dict`).
    Plain function (also used in-process by the benchmark); :data:`process_chunk` is its Ray task.
    """
    global _scratch
    t0 = time.perf_counter()
    store = open_results_store(store_uri)
    attempt = store.mark_attempt(job_id, k)
    proc = get_processor(store, GridJobSpec.from_dict(spec))
    if _scratch is None or not os.path.isdir(_scratch):
        _scratch = tempfile.mkdtemp(prefix="graspgrid-worker-")
    t1, c1 = time.perf_counter(), time.thread_time()
    summary = proc.process(k, _scratch)
    cpu = time.thread_time() - c1  # this thread's CPU: the filter and a one-thread simulator run on it
    local = Path(summary.path)
    try:
        data = local.read_bytes()
    finally:
        local.unlink(missing_ok=True)
    relpath = local.relative_to(_scratch).as_posix()
    t2 = time.perf_counter()
    stored = store.write_chunk_bytes(job_id, relpath, data, k)
    t3 = time.perf_counter()
    return ChunkManifest.of(
        k,
        stored,
        rows=summary.rows,
        poses=summary.poses,
        counts=summary.counts,
        attempt=attempt,
        simulated=int(summary.simulated),
        sim_succeeded=int(summary.succeeded),
        pid=os.getpid(),
        seconds=round(t3 - t0, 6),
        setup_seconds=round(t1 - t0, 6),
        compute_seconds=round(t2 - t1, 6),
        store_seconds=round(t3 - t2, 6),
        # per phase (wall) and the compute's CPU-seconds: what bench/projection.py extrapolates a job's cost from
        filter_seconds=round(summary.filter_seconds, 6),
        sim_seconds=round(summary.sim_seconds, 6),
        write_seconds=round(summary.write_seconds, 6),
        compute_cpu_seconds=round(cpu, 6),
    ).to_dict()


process_chunk = ray.remote(num_cpus=1)(run_chunk)
"""``run_chunk`` as a Ray task (one CPU). The scheduler sets ``max_retries`` and ``retry_exceptions``."""

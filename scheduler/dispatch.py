"""The dispatch loop: ledger -> Ray tasks -> ledger, with a bounded number in flight.

One background thread. Each round it

1. asks the ledger to :meth:`~scheduler.ledger.Ledger.claim` as many chunks as there
   are free slots (at most ``max_in_flight`` tasks exist at any time, so memory is
   bounded by that, not by a job's chunk count);
2. submits each as a :data:`workers.chunk_task.process_chunk` task (an evaluation job's
   chunks as :mod:`workers.eval_task` tasks, a benchmark's as :mod:`workers.benchmark_task` tasks, a grasp
   job's as :mod:`workers.grasp_job_task` tasks) with Ray
   ``max_retries`` (worker or node death, and :class:`~graspgrid.errors.RetryableError`
   through ``retry_exceptions``);
3. ``ray.wait`` s for results and commits each returned manifest to the ledger.

Failure policy:

* a :class:`~graspgrid.errors.DeterministicError` (or any other exception a task
  raises that is not retryable) fails that chunk with ``"<Type>: <message>"`` recorded;
  the job carries on, and ends ``failed`` with its other chunks' results intact;
* once Ray's own retries are spent on a retryable failure, the controller resubmits
  the chunk, up to ``max_submissions`` times in all, then fails it;
* cancel: the job stops being claimed, its in-flight tasks get ``ray.cancel`` and
  their results are dropped.

Delivery is at least once: a chunk can execute more than once (Ray retries a task
whose worker died after it wrote; a restarted controller resubmits chunks it had in
flight). Each execution replaces the chunk's file, and the ledger counts a chunk once.
"""

from __future__ import annotations

import logging
import threading
import time

import ray
from ray.exceptions import RayTaskError, TaskCancelledError

from graspgrid.errors import DeterministicError, RetryableError, SpecError
from graspgrid.io.results_store import ChunkManifest, ResultsStore
from graspgrid.job_spec import GridJobSpec
from graspgrid.scoring.benchmark_spec import BenchmarkJobSpec
from graspgrid.scoring.evaluation_spec import EvaluationJobSpec

from .ledger import Ledger
from .ledger_rows import JobRow

log = logging.getLogger("graspgrid.scheduler")


class Scheduler:
    """Runs the dispatch loop for one ledger + store on the connected Ray cluster."""

    def __init__(
        self,
        ledger: Ledger,
        store: ResultsStore,
        *,
        max_in_flight: int | None = None,
        max_retries: int = 4,
        max_submissions: int = 3,
        poll_s: float = 0.2,
        task_options: dict | None = None,
    ):
        self.ledger = ledger
        self.store = store
        if max_in_flight is None or max_in_flight <= 0:
            cpus = int(ray.cluster_resources().get("CPU", 1)) if ray.is_initialized() else 1
            max_in_flight = 2 * max(1, cpus)
        self.max_in_flight = int(max_in_flight)
        self.max_retries = int(max_retries)
        self.max_submissions = int(max_submissions)
        self.poll_s = poll_s
        self.task_options = dict(task_options or {})
        self._inflight: dict[ray.ObjectRef, tuple[str, int]] = {}
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.max_in_flight_seen = 0
        self.last_error: str | None = None

    # ------------------------------------------------------------------ control

    def start(self) -> Scheduler:
        n = self.ledger.recover()
        if n:
            log.info("resuming: %d chunks that were in flight go back to pending", n)
        self._thread = threading.Thread(target=self._run, name="graspgrid-dispatch", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout: float = 10.0) -> None:
        self._stop.set()
        self._wake.set()
        if self._thread:
            self._thread.join(timeout)

    def wake(self) -> None:
        """Call after submitting or cancelling a job so the loop notices at once."""
        self._wake.set()

    @property
    def alive(self) -> bool:
        return bool(self._thread and self._thread.is_alive())

    @property
    def in_flight(self) -> int:
        return len(self._inflight)

    def wait_job(self, job_id: str, timeout: float | None = None, poll_s: float = 0.1) -> JobRow:
        """Block until the job is finished (succeeded / failed / cancelled); returns its ledger row."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            job = self.ledger.get_job(job_id)
            if job.state in ("succeeded", "failed", "cancelled") and job.manifest_at is not None:
                return job
            if deadline is not None and time.monotonic() > deadline:
                raise TimeoutError(f"job {job_id} still {job.state} after {timeout} s")
            time.sleep(poll_s)

    # ------------------------------------------------------------------ loop

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self._round()
            except Exception as e:  # keep dispatching; the ledger stays the source of truth
                self.last_error = f"{type(e).__name__}: {e}"
                log.exception("dispatch round failed")
                time.sleep(self.poll_s)
        for ref in list(self._inflight):
            ray.cancel(ref, force=False)

    def _round(self) -> None:
        self._cancel_requested()
        for job_id, k, spec in self.ledger.claim(self.max_in_flight - len(self._inflight)):
            self._submit(job_id, k, spec)
        self.max_in_flight_seen = max(self.max_in_flight_seen, len(self._inflight))
        self._publish()
        if not self._inflight:
            self._wake.wait(self.poll_s)
            self._wake.clear()
            return
        refs = list(self._inflight)
        ready, rest = ray.wait(refs, num_returns=1, timeout=self.poll_s)
        if ready and rest:
            more, _ = ray.wait(rest, num_returns=len(rest), timeout=0)
            ready += more
        for ref in ready:
            self._handle(ref)

    def _submit(self, job_id: str, k: int, spec: dict) -> None:
        opts = dict(max_retries=self.max_retries, retry_exceptions=[RetryableError], **self.task_options)
        if spec.get("kind") == "benchmark":
            from workers.benchmark_task import final_task as bench_final
            from workers.benchmark_task import grasp_chunk_task

            try:
                bench = BenchmarkJobSpec.from_dict(spec)
            except SpecError as e:  # a stored spec this version cannot read: no task can run it
                self.ledger.fail_chunk(job_id, k, f"{type(e).__name__}: {e}", retry=False, max_submissions=self.max_submissions)
                return
            if k == bench.num_grasp_chunks:  # the gated last chunk: score what the ledger says is committed
                ref = bench_final.options(**opts).remote(self.store.uri, job_id, bench, k, self.ledger.committed(job_id))
            else:
                ref = grasp_chunk_task.options(**opts).remote(self.store.uri, job_id, bench, k)
        elif spec.get("kind") == "grasps":  # a sequential job: the ledger claims batch k once batches < k are committed
            from graspgrid.scoring.grasp_job import GraspJobSpec
            from workers.grasp_job_task import batch_task

            try:
                grasps = GraspJobSpec.from_dict(spec)
            except SpecError as e:  # a stored spec this version cannot read: no task can run it
                self.ledger.fail_chunk(job_id, k, f"{type(e).__name__}: {e}", retry=False, max_submissions=self.max_submissions)
                return
            ref = batch_task.options(**opts).remote(self.store.uri, job_id, grasps.to_dict(), k, self.ledger.committed(job_id))
        elif spec.get("kind") == "evaluation":
            from workers.eval_task import final_task, sample_chunk_task

            try:
                job = EvaluationJobSpec.from_dict(spec)
            except SpecError as e:  # a stored spec this version cannot read: no task can run it
                self.ledger.fail_chunk(job_id, k, f"{type(e).__name__}: {e}", retry=False, max_submissions=self.max_submissions)
                return
            if k == job.num_sample_chunks:  # the gated last chunk: score what the ledger says is committed
                ref = final_task.options(**opts).remote(self.store.uri, job_id, job, k, self.ledger.committed(job_id))
            else:
                ref = sample_chunk_task.options(**opts).remote(self.store.uri, job_id, job, k)
        else:
            from workers.chunk_task import process_chunk

            try:
                grid_job = GridJobSpec.from_dict(spec)
            except SpecError as e:  # a stored spec this version cannot read: no task can run it
                self.ledger.fail_chunk(job_id, k, f"{type(e).__name__}: {e}", retry=False, max_submissions=self.max_submissions)
                return
            ref = process_chunk.options(**opts).remote(self.store.uri, job_id, grid_job, k)
        self._inflight[ref] = (job_id, k)

    def _handle(self, ref: ray.ObjectRef) -> None:
        job_id, k = self._inflight.pop(ref)
        try:
            m = ray.get(ref)
        except TaskCancelledError:
            return
        except RayTaskError as e:
            cause = e.cause if getattr(e, "cause", None) is not None else e
            if self._cancelled(job_id):
                return
            retry = isinstance(cause, RetryableError) and not isinstance(cause, DeterministicError)
            self.ledger.fail_chunk(job_id, k, f"{type(cause).__name__}: {cause}", retry=retry, max_submissions=self.max_submissions)
            return
        except ray.exceptions.RayError as e:  # worker / node / object lost after Ray's retries
            if not self._cancelled(job_id):
                self.ledger.fail_chunk(job_id, k, f"{type(e).__name__}: {str(e)[:500]}", retry=True, max_submissions=self.max_submissions)
            return
        if not self._cancelled(job_id):
            self.ledger.commit_chunk(job_id, k, m)

    def _cancelled(self, job_id: str) -> bool:
        job = self.ledger.get_job(job_id)
        return job is None or job.cancel_requested

    def _cancel_requested(self) -> None:
        jobs = {j for j, _ in self._inflight.values()}
        for job_id in jobs:
            if self._cancelled(job_id):
                for ref, (j, _) in list(self._inflight.items()):
                    if j == job_id:
                        ray.cancel(ref, force=False)
                        del self._inflight[ref]

    def _publish(self) -> None:
        """Write the manifest of each finished job to the store (once)."""
        for job_id in self.ledger.unpublished():
            write_manifest(self.ledger, self.store, job_id)
            self.ledger.mark_published(job_id)


def manifest(ledger: Ledger, store: ResultsStore, job_id: str, *, limit: int | None = None, offset: int = 0) -> dict:
    """The job's manifest: its spec, counters and its committed chunks (path, rows, sha256, bytes), by number.

    ``limit``/``offset`` page the chunk list (in SQL); the counters always cover the whole job.
    """
    job = ledger.get_job(job_id)
    chunks = [ChunkManifest.from_dict(m).published() for m in ledger.committed(job_id, limit=limit, offset=offset)]
    return {
        "job_id": job_id,
        "state": job.state,
        "object_id": job.object_id,
        "grid_hash": job.grid_hash,
        "spec": job.spec,
        "store": store.display_uri,
        "dataset": "dataset",
        "num_chunks": job.num_chunks,
        "chunks_committed": job.chunks_done,
        "chunks_failed": job.chunks_failed,
        "total_poses": job.total_poses,
        "rows": job.rows,
        "chunks": chunks,
    }


def write_manifest(ledger: Ledger, store: ResultsStore, job_id: str) -> dict:
    m = manifest(ledger, store, job_id)
    store.write_manifest(job_id, m)
    return m

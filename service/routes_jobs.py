"""``/v1/jobs``: submit, list, inspect, cancel, results manifest, chunk download."""

from __future__ import annotations

import threading
import time
from typing import Annotated

from cachetools import LRUCache
from fastapi import APIRouter, HTTPException, Path, Query, Response
from fastapi.concurrency import run_in_threadpool

from graspgrid.grippers.resolver import GripperResolver
from graspgrid.job_spec import GridJobSpec
from scheduler.dispatch import manifest
from scheduler.jobs import CostConfirmationRequiredError, submit_job
from scheduler.ledger import TERMINAL, Ledger
from scheduler.ledger_rows import ChunkSummary, JobRow

from .deps import Authorized, CostMemoDep, CpuSlotsDep, GrippersDep, IdempotencyKey, LedgerDep, SchedulerDep, SettingsDep, StoreDep
from .models import JobList, JobRequest, JobState, JobStatus, Manifest

router = APIRouter(prefix="/v1/jobs", tags=["jobs"], dependencies=[Authorized])
JobId = Annotated[str, Path(max_length=64, description="job id (32 hex digits)")]
NOT_FOUND = {404: {"description": "unknown job"}}
# where the result of an evaluation's / benchmark's final chunk is served (it is not a Parquet chunk)
_FINAL_RESULT = {"evaluation": "/v1/evaluations/{id}/curves", "benchmark": "/v1/benchmarks/{id}/score"}


def job_status(ledger: Ledger, job: JobRow, summary: ChunkSummary | None = None) -> JobStatus:
    """The API view of a ledger row; ``summary`` (from :meth:`Ledger.chunk_summaries`) saves its two queries."""
    if summary is None:
        summary = ledger.chunk_summaries([job.job_id])[job.job_id]
    now = time.time()
    j = job
    elapsed = ((j.finished_at or now) - j.started_at) if j.started_at else 0.0
    rate = j.poses_done / elapsed if elapsed > 0 else 0.0
    remaining = j.total_poses - j.poses_done
    eta = None if j.state not in ("queued", "running") else (remaining / rate if rate > 0 else None)
    return JobStatus(
        job_id=j.job_id,
        state=j.state,
        object_id=j.object_id,
        grid_hash=j.grid_hash,
        spec=j.spec,
        cancel_requested=j.cancel_requested,
        created_at=j.created_at,
        started_at=j.started_at,
        finished_at=j.finished_at,
        chunks={"total": j.num_chunks, "done": j.chunks_done, "failed": j.chunks_failed},
        poses={
            "total": j.total_poses,
            "enumerated": j.poses_done,
            "feasible": j.feasible,
            "empty": j.empty,
            "collision": j.collision,
            "simulated": j.simulated,
            "succeeded": j.sim_succeeded,
        },
        rows=j.rows,
        throughput=round(rate, 3),
        eta_s=None if eta is None else round(eta, 3),
        attempts=summary.attempts.as_dict(),
        error=j.error,
        errors=[e.as_dict() for e in summary.errors],
    )


def job_spec(req: JobRequest, grippers: GripperResolver) -> GridJobSpec:
    """The request as the job's one typed spec; SpecError (422) naming the field.

    An omitted ``simulation`` is the default spec for the grid's gripper; one given without
    ``gripper`` gets that gripper; null (or ``simulate: false``) filters only. The stored spec
    carries the whole simulation spec, ``gripper_hash`` included, so workers check the geometry
    they load against the one submitted. ``grippers`` finds the gripper named (built-ins and this
    store's uploads).
    """
    simulation = None if req.simulation is None else ({} if "simulation" not in req.model_fields_set else req.simulation)
    return GridJobSpec.from_request(
        req.object_id,
        step=req.grid.step,
        so3_level=req.grid.so3_level,
        chunk_size=req.chunk_size,
        gripper=req.grid.gripper,
        simulation=simulation,
        include_rejected=req.include_rejected,
        grippers=grippers,
    )


def refuse_if_finished(job: JobRow) -> None:
    """409 for a cancel of a job (or evaluation) that has already finished: nothing changes."""
    if job.state in TERMINAL:
        raise HTTPException(409, f"{job.job_id} has already {'been ' if job.state == 'cancelled' else ''}{job.state}: nothing to cancel")


def _job_or_404(ledger: Ledger, job_id: str) -> JobRow:
    job = ledger.get_job(job_id)
    if job is None:
        raise HTTPException(404, f"unknown job {job_id!r}")
    if job.kind == "evaluation":
        raise HTTPException(404, f"{job_id} is an evaluation: see /v1/evaluations/{job_id}")
    return job


@router.post(
    "",
    response_model=JobStatus,
    status_code=201,
    responses={
        200: {"description": "an earlier submission with this Idempotency-Key"},
        404: {"description": "unknown object"},
        409: {"description": "Idempotency-Key reused"},
        422: {
            "description": "spec out of bounds, a grid over GRASPGRID_MAX_JOB_POSES, or one over GRASPGRID_CONFIRM_POSES "
            'without "confirm": true (reason given)'
        },
        429: {"description": "GRASPGRID_MAX_ACTIVE_JOBS jobs already queued or running, or every CPU slot busy (see Retry-After)"},
    },
)
async def create_job(
    req: JobRequest,
    response: Response,
    ledger: LedgerDep,
    scheduler: SchedulerDep,
    settings: SettingsDep,
    cpu: CpuSlotsDep,
    grippers: GrippersDep,
    costs: CostMemoDep,
    idempotency_key: IdempotencyKey = None,
) -> JobStatus:
    """Plan a job (object, grid spec, chunk size, simulation) into chunks and queue it.

    Without `grid` the grid is `graspgrid run`'s coarse one (2 cm / L = 1). A grid of more than
    GRASPGRID_CONFIRM_POSES poses (default 5e7) needs `"confirm": true`; POST /v1/plans gives the size
    without starting anything. So does one that `POST /v1/plans?budget_s=S` estimated (within the hour) at more
    than GRASPGRID_CONFIRM_CPU_HOURS CPU-hours. Without a `simulation` field the feasible poses are simulated with the
    default SimulationSpec, as `graspgrid run` does; `"simulate": false` (or `"simulation": null`) filters
    only. Planning runs on a worker thread under the CPU slots (GRASPGRID_MAX_CPU_REQUESTS).
    """

    def plan_and_submit():  # on a worker thread: resolving an uploaded gripper reads the store, planning is CPU
        spec = job_spec(req, grippers)
        planned = None if req.confirm else costs.get(spec.request_hash())
        if planned is not None and planned[1] > settings.confirm_cpu_hours:
            raise CostConfirmationRequiredError(planned[0], settings.confirm_poses, planned[1], settings.confirm_cpu_hours)
        return submit_job(
            ledger,
            spec,
            idempotency_key=idempotency_key,
            max_poses=settings.max_job_poses,
            max_active=settings.max_active_jobs,
            confirm_poses=settings.confirm_poses,
            confirmed=req.confirm,
            grippers=grippers,
        )

    job, created = await cpu.run(plan_and_submit)
    if created:
        scheduler.wake()
    else:
        response.status_code = 200
    return job_status(ledger, job)


@router.get("", response_model=JobList)
def list_jobs(
    ledger: LedgerDep,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    offset: Annotated[int, Query(ge=0, le=10**9)] = 0,
    state: JobState | None = None,
) -> Response:
    """A page of grid jobs, newest first (a constant number of ledger queries per page)."""
    jobs = ledger.list_jobs(limit=limit, offset=offset, state=state, kind="grid")
    parts = {j.job_id: _finished.get(j) for j in jobs}
    missing = [j for j in jobs if parts[j.job_id] is None]
    summaries = ledger.chunk_summaries([j.job_id for j in missing])
    for j in missing:
        parts[j.job_id] = _finished.put(j, job_status(ledger, j, summaries[j.job_id]).model_dump_json().encode())
    body = b'{"jobs":[' + b",".join(parts[j.job_id] for j in jobs) + b'],"limit":%d,"offset":%d}' % (limit, offset)
    return Response(body, media_type="application/json")


@router.get("/{job_id}", response_model=JobStatus, responses=NOT_FOUND)
def get_job(job_id: JobId, ledger: LedgerDep) -> Response:
    job = _job_or_404(ledger, job_id)
    body = _finished.get(job) or _finished.put(job, job_status(ledger, job).model_dump_json().encode())
    return Response(body, media_type="application/json")


class _FinishedStatuses:
    """Serialised statuses of finished jobs, which no longer change, so polls skip rebuilding them.

    The polled routes answer with these bytes directly (each status was validated when it was
    built; FastAPI's response_model pass would dump, validate and dump it again). An entry is used
    only while the row's fields that a status shows still match; at most ``size`` are kept.
    """

    def __init__(self, size: int = 4096):
        self.size = size
        self._entries: LRUCache[str, tuple[tuple, bytes]] = LRUCache(maxsize=size)  # least recently used evicted
        self._lock = threading.Lock()  # cachetools' caches are not thread-safe

    @staticmethod
    def _version(job: JobRow) -> tuple:
        return (job.state, job.cancel_requested, job.chunks_done, job.chunks_failed, job.rows, job.finished_at, job.error)

    def get(self, job: JobRow) -> bytes | None:
        with self._lock:
            hit = self._entries.get(job.job_id)
        return hit[1] if hit is not None and hit[0] == self._version(job) else None

    def put(self, job: JobRow, body: bytes) -> bytes:
        if job.state in TERMINAL:
            with self._lock:
                self._entries[job.job_id] = (self._version(job), body)
        return body


_finished = _FinishedStatuses()


@router.post("/{job_id}/cancel", response_model=JobStatus, responses={**NOT_FOUND, 409: {"description": "the job has already finished"}})
def cancel_job(job_id: JobId, ledger: LedgerDep, scheduler: SchedulerDep) -> JobStatus:
    """Stop dispatching the job's chunks and cancel those in flight. A finished job is left exactly as it is: 409."""
    refuse_if_finished(_job_or_404(ledger, job_id))
    job = ledger.request_cancel(job_id)
    scheduler.wake()
    return job_status(ledger, job)


@router.get("/{job_id}/results", response_model=Manifest, responses=NOT_FOUND)
def job_results(
    job_id: JobId,
    ledger: LedgerDep,
    store: StoreDep,
    limit: Annotated[int, Query(ge=1, le=100_000)] = 10_000,
    offset: Annotated[int, Query(ge=0, le=10**9)] = 0,
) -> Manifest:
    """The job's manifest so far: committed chunks with rows and sha256 (a page of them), and the dataset's place."""
    _job_or_404(ledger, job_id)
    m = manifest(ledger, store, job_id, limit=limit, offset=offset)
    return Manifest(**m, limit=limit, offset=offset)


@router.get(
    "/{job_id}/chunks/{chunk}",
    response_class=Response,
    responses={200: {"content": {"application/vnd.apache.parquet": {}}, "description": "the chunk's Parquet file"}, **NOT_FOUND},
)
async def download_chunk(
    job_id: JobId,
    ledger: LedgerDep,
    store: StoreDep,
    chunk: Annotated[int, Path(ge=0, le=1 << 40, description="chunk number")],
) -> Response:
    """Download one committed chunk's Parquet file by its number.

    An evaluation's or benchmark's last chunk scores the others and stores a result file
    (``evaluation/curves.json`` / ``evaluation/score.json``), not a Parquet chunk: 404 naming the route that serves it.
    """
    job = _job_or_404(ledger, job_id)
    row = ledger.chunk(job_id, chunk)
    if row is None or row.state != "committed":
        raise HTTPException(404, f"chunk {chunk} of job {job_id} is not committed")
    if (row.manifest or {}).get("kind") == "final" or not (row.relpath or "").endswith(".parquet"):
        where = _FINAL_RESULT.get(job.kind, "")
        raise HTTPException(
            404,
            f"chunk {chunk} of {job.kind} job {job_id} is its final scoring chunk: it has no Parquet file"
            + (f"; its result is GET {where.format(id=job_id)}" if where else ""),
        )
    data = await run_in_threadpool(store.read_chunk_bytes, job_id, row.relpath)
    return Response(
        data,
        media_type="application/vnd.apache.parquet",
        headers={"ETag": f'"{row.sha256}"', "Content-Disposition": f'attachment; filename="chunk-{chunk:08d}.parquet"'},
    )

"""``/v1/grasp-jobs``: up to n diverse held grasps of an uploaded object, by the adaptive sampler on the workers.

``POST /v1/grasp-jobs`` {object_id, gripper, n, budget_s, batch, seed} → 201 and the job's status; the
job (:mod:`scheduler.grasp_jobs`) runs one batch of the sampler per chunk, sequentially, on the Ray
workers, and stops at n held grasps or once its CPU-seconds reach ``budget_s`` (it then succeeds
with what it found). ``GET /v1/grasp-jobs/{id}`` is its progress (held so far, simulations, CPU-seconds,
held per CPU-second); once it has succeeded, ``GET /v1/grasp-jobs/{id}/files/{name}`` downloads the
result: ``grasps.h5`` (ACRONYM), ``grasps.json`` (GraspGen), ``grasps.npz``, ``grasps.parquet`` (pose
table) and ``summary.json``. Any of these can be scored against a reference with ``POST /v1/grasp-sets``
then ``POST /v1/benchmarks``, or ``graspgrid score``. Bad input (n, budget over the deployment's
GRASPGRID_MAX_GRASP_N / GRASPGRID_MAX_GRASP_BUDGET_S, no feasible grasp after a bounded search) → 422
naming the reason.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Path, Response
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel, ConfigDict, Field

from graspgrid.grippers.description import DEFAULT_GRIPPER
from graspgrid.scoring.grasp_job import DEFAULT_BATCH, KIND, MAX_BATCH, GraspJobSpec
from scheduler.grasp_jobs import grasp_job_progress, submit_grasp_job
from scheduler.ledger import Ledger
from scheduler.ledger_rows import JobRow

from .deps import Authorized, CpuSlotsDep, IdempotencyKey, LedgerDep, SchedulerDep, SettingsDep, StoreDep
from .routes_jobs import refuse_if_finished

router = APIRouter(prefix="/v1/grasp-jobs", tags=["grasp-jobs"], dependencies=[Authorized])
GraspJobId = Annotated[str, Path(max_length=64, description="grasp job id (32 hex digits)")]
FILES = {
    "grasps.h5": "application/x-hdf5",
    "grasps.json": "application/json",
    "grasps.npz": "application/octet-stream",
    "grasps.parquet": "application/vnd.apache.parquet",
    "summary.json": "application/json",
}


class GraspJobRequest(BaseModel):
    """A grasp job: n diverse held grasps of ``object_id`` for ``gripper``, within ``budget_s`` CPU-seconds."""

    model_config = ConfigDict(extra="forbid")

    object_id: str = Field(max_length=64, description="an uploaded object's id (POST /v1/objects)")
    gripper: str = Field(DEFAULT_GRIPPER, max_length=128, description="a built-in gripper or an uploaded gripper's id")
    n: int = Field(1000, description="held grasps wanted (> 0)")
    budget_s: float = Field(600.0, description="budget [CPU-seconds of the workers] (> 0)")
    batch: int = Field(DEFAULT_BATCH, description=f"poses per batch = per Ray task (1 … {MAX_BATCH})")
    seed: int = Field(0, description="the sampler's seed")
    max_sims: int = Field(0, description="simulations at most (0: 50 n)")


class GraspJobStatus(BaseModel):
    grasp_job_id: str
    state: str
    object_id: str
    spec: dict[str, Any]
    progress: dict[str, Any]
    cancel_requested: bool
    created_at: float
    started_at: float | None
    finished_at: float | None
    links: dict[str, str]
    error: str | None
    errors: list[dict[str, Any]]


def grasp_job_status(ledger: Ledger, job: JobRow) -> GraspJobStatus:
    gid = job.job_id
    links = {"status": f"/v1/grasp-jobs/{gid}"}
    if job.state == "succeeded":
        links.update({name: f"/v1/grasp-jobs/{gid}/files/{name}" for name in FILES})
    return GraspJobStatus(
        grasp_job_id=gid,
        state=job.state,
        object_id=job.object_id,
        spec=job.spec,
        progress=grasp_job_progress(ledger, job),
        cancel_requested=job.cancel_requested,
        created_at=job.created_at,
        started_at=job.started_at,
        finished_at=job.finished_at,
        links=links,
        error=job.error,
        errors=[e.as_dict() for e in ledger.job_errors(gid)],
    )


def _grasp_job_or_404(ledger: Ledger, gid: str) -> JobRow:
    job = ledger.get_job(gid)
    if job is None or job.kind != KIND:
        raise HTTPException(404, f"unknown grasp job {gid!r}")
    return job


@router.post(
    "",
    response_model=GraspJobStatus,
    status_code=201,
    responses={
        200: {"description": "an earlier submission with this Idempotency-Key"},
        404: {"description": "unknown object"},
        409: {"description": "Idempotency-Key reused for another request"},
        422: {"description": "bad n, budget, batch, gripper, or no feasible grasp for the gripper (reason given)"},
        429: {"description": "GRASPGRID_MAX_ACTIVE_JOBS jobs queued or running, or every CPU slot busy"},
    },
)
async def create_grasp_job(
    req: GraspJobRequest,
    response: Response,
    ledger: LedgerDep,
    store: StoreDep,
    scheduler: SchedulerDep,
    settings: SettingsDep,
    cpu: CpuSlotsDep,
    idempotency_key: IdempotencyKey = None,
) -> GraspJobStatus:
    """Queue a grasp job. The bounded feasibility search loads the object: it runs under the CPU slots."""
    spec = GraspJobSpec(**req.model_dump())  # SpecError (422) naming the field
    status, created = await cpu.run(_submit, spec, ledger, store, settings, idempotency_key)
    if created:
        scheduler.wake()
    else:
        response.status_code = 200
    return status


def _submit(spec: GraspJobSpec, ledger: Ledger, store, settings, idempotency_key: str | None):
    job, created = submit_grasp_job(
        ledger,
        store,
        spec,
        idempotency_key=idempotency_key,
        max_n=settings.max_grasp_n,
        max_budget_s=settings.max_grasp_budget_s,
        max_active=settings.max_active_jobs,
        search_limit=settings.grasp_search,
    )
    return grasp_job_status(ledger, job), created


@router.get("/{grasp_job_id}", response_model=GraspJobStatus, responses={404: {"description": "unknown grasp job"}})
def get_grasp_job(grasp_job_id: GraspJobId, ledger: LedgerDep) -> GraspJobStatus:
    return grasp_job_status(ledger, _grasp_job_or_404(ledger, grasp_job_id))


@router.post("/{grasp_job_id}/cancel", response_model=GraspJobStatus, responses={404: {}, 409: {"description": "already finished"}})
def cancel_grasp_job(grasp_job_id: GraspJobId, ledger: LedgerDep, scheduler: SchedulerDep) -> GraspJobStatus:
    refuse_if_finished(_grasp_job_or_404(ledger, grasp_job_id))
    job = ledger.request_cancel(grasp_job_id)
    scheduler.wake()
    return grasp_job_status(ledger, job)


@router.get(
    "/{grasp_job_id}/files/{name}",
    response_class=Response,
    responses={200: {"description": "a result file: " + ", ".join(FILES)}, 404: {"description": "unknown job or file, or not finished"}},
)
async def grasp_job_file(
    grasp_job_id: GraspJobId, name: Annotated[str, Path(max_length=32)], ledger: LedgerDep, store: StoreDep
) -> Response:
    job = _grasp_job_or_404(ledger, grasp_job_id)
    if name not in FILES:
        raise HTTPException(404, f"no file {name!r}: one of {', '.join(FILES)}")
    if job.state != "succeeded":
        raise HTTPException(404, f"grasp job {grasp_job_id} is {job.state}: its files exist once it has succeeded")
    try:
        data = await run_in_threadpool(store.read_eval_file, grasp_job_id, name)
    except FileNotFoundError:
        raise HTTPException(404, f"grasp job {grasp_job_id} has no {name}") from None
    return Response(data, media_type=FILES[name], headers={"Content-Disposition": f'attachment; filename="{name}"'})

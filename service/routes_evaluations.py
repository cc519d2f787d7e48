"""``/v1/evaluations``: score a sampler against a finished reference job (curves, plot, missed grasps, samples)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, HTTPException, Path, Query, Response
from fastapi.concurrency import run_in_threadpool

from graspgrid.scoring.evaluation_spec import EvaluationJobSpec, EvaluationSpec
from scheduler.evaluations import submit_evaluation
from scheduler.ledger import Ledger
from scheduler.ledger_rows import ChunkSummary, JobRow

from .deps import Authorized, CpuSlotsDep, IdempotencyKey, LedgerDep, SchedulerDep, SettingsDep, StoreDep
from .models import EvaluationList, EvaluationRequest, EvaluationStatus, JobState
from .routes_jobs import refuse_if_finished

router = APIRouter(prefix="/v1/evaluations", tags=["evaluations"], dependencies=[Authorized])
EvalId = Annotated[str, Path(max_length=64, description="evaluation id (32 hex digits)")]
NOT_FOUND = {404: {"description": "unknown evaluation, or its result is not written yet"}}
FILES = {
    "curves": ("curves.json", "application/json"),
    "plot": ("coverage.png", "image/png"),
    "missed": ("missed.parquet", "application/vnd.apache.parquet"),
}


def evaluation_status(
    ledger: Ledger, job: JobRow, committed: list[dict] | None = None, summary: ChunkSummary | None = None
) -> EvaluationStatus:
    """The API view of an evaluation's ledger row; ``committed`` and ``summary`` (batched by the list) save queries."""
    spec, eid = job.spec, job.job_id
    ev = EvaluationJobSpec.from_dict(spec)
    committed = ledger.committed(eid) if committed is None else committed
    samples = [m for m in committed if m.get("kind") != "final"]
    final = next((m for m in committed if m.get("kind") == "final"), None)
    links = {"status": f"/v1/evaluations/{eid}"}
    if final is not None:
        links.update({k: f"/v1/evaluations/{eid}/{k}" for k in FILES})
    links["samples"] = f"/v1/evaluations/{eid}/samples/{{chunk}}"
    return EvaluationStatus(
        evaluation_id=eid,
        state=job.state,
        reference_job_id=ev.reference_job_id,
        object_id=job.object_id,
        sampler=ev.evaluation.sampler,
        params=dict(ev.evaluation.params),
        spec=spec,
        cancel_requested=job.cancel_requested,
        created_at=job.created_at,
        started_at=job.started_at,
        finished_at=job.finished_at,
        chunks={"total": job.num_chunks, "done": job.chunks_done, "failed": job.chunks_failed},
        samples={
            "budget": ev.evaluation.n,
            "drawn": job.rows,  # the final chunk adds no rows
            "candidates": sum(m.get("attempts_drawn", 0) for m in samples),
            "simulated": job.simulated,
            "succeeded": job.sim_succeeded,
        },
        cpu_seconds=round(sum(m.get("cpu_seconds", 0.0) for m in samples), 6),
        result=final["summary"] if final is not None else None,
        links=links,
        error=job.error,
        errors=[e.as_dict() for e in (summary.errors if summary is not None else ledger.job_errors(eid))],
    )


def evaluation_spec(req: EvaluationRequest) -> EvaluationSpec:
    """The request's EvaluationSpec; SpecError (HTTP 422, the reason named) for a value the spec rejects."""
    return EvaluationSpec.from_request(req.model_dump(exclude={"reference_job_id"}))


def _evaluation_or_404(ledger: Ledger, eid: str) -> JobRow:
    job = ledger.get_job(eid)
    if job is None or job.kind != "evaluation":
        raise HTTPException(404, f"unknown evaluation {eid!r}")
    return job


@router.post(
    "",
    response_model=EvaluationStatus,
    status_code=201,
    responses={
        200: {"description": "an earlier submission with this Idempotency-Key"},
        404: {"description": "unknown reference job"},
        409: {"description": "reference job not finished yet, or Idempotency-Key reused"},
        422: {"description": "bad sampler, parameter or budget (reason given)"},
        429: {"description": "GRASPGRID_MAX_ACTIVE_JOBS jobs queued or running, or every CPU slot busy (see Retry-After)"},
    },
)
async def create_evaluation(
    req: EvaluationRequest,
    response: Response,
    ledger: LedgerDep,
    store: StoreDep,
    scheduler: SchedulerDep,
    settings: SettingsDep,
    cpu: CpuSlotsDep,
    idempotency_key: IdempotencyKey = None,
) -> EvaluationStatus:
    """Run sampler S up to n feasible samples on the workers, simulate them, and score them against the reference.

    Planning loads the reference object's mesh: it runs on a worker thread under the controller's CPU slots.
    """
    if req.n > settings.max_evaluation_samples:
        raise HTTPException(
            422,
            f"n = {req.n:,} samples is over this service's limit of "
            f"{settings.max_evaluation_samples:,} (GRASPGRID_MAX_EVALUATION_SAMPLES): ask for "
            "fewer, or ask the operator to raise GRASPGRID_MAX_EVALUATION_SAMPLES",
        )
    job, created = await cpu.run(_submit, req, ledger, store, settings, idempotency_key)
    if created:
        scheduler.wake()
    else:
        response.status_code = 200
    return job


def _submit(req: EvaluationRequest, ledger: Ledger, store, settings, idempotency_key: str | None):
    job, created = submit_evaluation(
        ledger,
        store,
        req.reference_job_id,
        evaluation_spec(req),
        idempotency_key=idempotency_key,
        max_samples=settings.max_evaluation_samples,
        max_active=settings.max_active_jobs,  # evaluations count toward the active-job limit too
    )
    return evaluation_status(ledger, job), created


@router.get("", response_model=EvaluationList)
def list_evaluations(
    ledger: LedgerDep,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    offset: Annotated[int, Query(ge=0, le=10**9)] = 0,
    state: JobState | None = None,
) -> EvaluationList:
    jobs = ledger.list_jobs(limit=limit, offset=offset, state=state, kind="evaluation")
    ids = [j.job_id for j in jobs]  # a constant number of queries per page
    committed, summaries = ledger.committed_by_job(ids), ledger.chunk_summaries(ids)
    return EvaluationList(
        evaluations=[evaluation_status(ledger, j, committed[j.job_id], summaries[j.job_id]) for j in jobs], limit=limit, offset=offset
    )


@router.get("/{evaluation_id}", response_model=EvaluationStatus, responses=NOT_FOUND)
def get_evaluation(evaluation_id: EvalId, ledger: LedgerDep) -> EvaluationStatus:
    return evaluation_status(ledger, _evaluation_or_404(ledger, evaluation_id))


@router.post(
    "/{evaluation_id}/cancel",
    response_model=EvaluationStatus,
    responses={**NOT_FOUND, 409: {"description": "the evaluation has already finished"}},
)
def cancel_evaluation(evaluation_id: EvalId, ledger: LedgerDep, scheduler: SchedulerDep) -> EvaluationStatus:
    """Stop the evaluation's sample chunks. A finished one is left exactly as it is: 409."""
    refuse_if_finished(_evaluation_or_404(ledger, evaluation_id))
    job = ledger.request_cancel(evaluation_id)
    scheduler.wake()
    return evaluation_status(ledger, job)


async def _result_file(ledger: Ledger, store, eid: str, what: str) -> Response:
    job = _evaluation_or_404(ledger, eid)
    name, media = FILES[what]
    if job.state != "succeeded":
        raise HTTPException(404, f"evaluation {eid} is {job.state}: its {name} exists once it has succeeded")
    try:
        data = await run_in_threadpool(store.read_eval_file, eid, name)
    except FileNotFoundError:
        raise HTTPException(404, f"evaluation {eid} has no {name}") from None
    return Response(data, media_type=media, headers={"Content-Disposition": f'inline; filename="{name}"'})


@router.get(
    "/{evaluation_id}/curves",
    response_class=Response,
    responses={
        200: {
            "content": {"application/json": {}},
            "description": "coverage curves vs samples and CPU-seconds, precision, robust coverage, missed grasps (curves.json)",
        },
        **NOT_FOUND,
    },
)
async def evaluation_curves(evaluation_id: EvalId, ledger: LedgerDep, store: StoreDep) -> Response:
    return await _result_file(ledger, store, evaluation_id, "curves")


@router.get(
    "/{evaluation_id}/plot",
    response_class=Response,
    responses={200: {"content": {"image/png": {}}, "description": "coverage curves, Fig. 4 style"}, **NOT_FOUND},
)
async def evaluation_plot(evaluation_id: EvalId, ledger: LedgerDep, store: StoreDep) -> Response:
    return await _result_file(ledger, store, evaluation_id, "plot")


@router.get(
    "/{evaluation_id}/missed",
    response_class=Response,
    responses={
        200: {
            "content": {"application/vnd.apache.parquet": {}},
            "description": "reference grasps farthest from the samples: rank, distance ρ [rad], pose",
        },
        **NOT_FOUND,
    },
)
async def evaluation_missed(evaluation_id: EvalId, ledger: LedgerDep, store: StoreDep) -> Response:
    return await _result_file(ledger, store, evaluation_id, "missed")


@router.get(
    "/{evaluation_id}/samples/{chunk}",
    response_class=Response,
    responses={200: {"content": {"application/vnd.apache.parquet": {}}, "description": "one sample chunk (chunk schema)"}, **NOT_FOUND},
)
async def evaluation_samples(
    evaluation_id: EvalId,
    ledger: LedgerDep,
    store: StoreDep,
    chunk: Annotated[int, Path(ge=0, le=1 << 40, description="sample chunk number")],
) -> Response:
    """Download one committed sample chunk (positions [m], quaternions w,x,y,z, simulation labels)."""
    job = _evaluation_or_404(ledger, evaluation_id)
    row = ledger.chunk(evaluation_id, chunk)
    sample_chunks = EvaluationJobSpec.from_dict(job.spec).num_sample_chunks
    if chunk >= sample_chunks or row is None or row.state != "committed":
        raise HTTPException(404, f"sample chunk {chunk} of evaluation {evaluation_id} is not committed")
    data = await run_in_threadpool(store.read_chunk_bytes, evaluation_id, row.relpath)
    return Response(
        data,
        media_type="application/vnd.apache.parquet",
        headers={"ETag": f'"{row.sha256}"', "Content-Disposition": f'attachment; filename="samples-{chunk:08d}.parquet"'},
    )

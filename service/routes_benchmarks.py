"""``/v1/benchmarks``: score a stored grasp set against a finished reference job, as a job on the workers.

``POST /v1/benchmarks`` ``{"reference_job", "grasp_set", optional "eps", "robust", "omega", "chunk_samples",
"missed_k", "checkpoints"}`` queues a benchmark (:mod:`scheduler.benchmarks`) and answers 201 with its status;
its progress shows here and at ``GET /v1/jobs/{id}`` (chunks, feasible, simulated, succeeded). Once it has
succeeded: ``/score`` (score.json: precision, feasible share, cov1 per ε, cov2, cov3, robust coverage, curves,
top-k), ``/plot`` (PNG) and ``/missed`` (Parquet). ``GET /v1/benchmarks?reference_job=`` lists a reference's.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, HTTPException, Path, Query, Response
from fastapi.concurrency import run_in_threadpool
from pydantic import Field, model_validator

from graspgrid.errors import SpecError
from graspgrid.scoring.benchmark_spec import BenchmarkJobSpec
from graspgrid.scoring.metrics import MAX_OMEGA, OMEGA_PAPER, omega_value, parse_eps
from scheduler.benchmarks import submit_benchmark
from scheduler.ledger import Ledger
from scheduler.ledger_rows import JobRow

from .deps import Authorized, CpuSlotsDep, IdempotencyKey, LedgerDep, SchedulerDep, SettingsDep, StoreDep
from .models import EPS_UNITS_HELP, JOB_ID, ChunkCounts, ChunkError, EpsValue, JobState, RobustRequest, Strict

router = APIRouter(prefix="/v1/benchmarks", tags=["benchmarks"], dependencies=[Authorized])
BenchId = Annotated[str, Path(pattern=JOB_ID, description="benchmark id (32 hex digits)")]
NOT_FOUND = {404: {"description": "unknown benchmark, or its result is not written yet"}}
FILES = {
    "score": ("score.json", "application/json"),
    "plot": ("coverage.png", "image/png"),
    "missed": ("missed.parquet", "application/vnd.apache.parquet"),
}


class BenchmarkRequest(Strict):
    reference_job: str = Field(pattern=JOB_ID, description="a succeeded grid job (the dense reference)")
    grasp_set: str = Field(pattern=r"^[0-9a-f]{16}$", description="a stored grasp set's id (POST /v1/grasp-sets)")
    eps: list[EpsValue] | None = Field(
        None, min_length=1, max_length=16, description=f"cov1 radii, each {EPS_UNITS_HELP}; default 1x and 2x the reference's resolution"
    )
    robust: RobustRequest | None = Field(None, description="the robust set robust_{ε,γ}(R); default ε = the largest eps, γ = 0.5")
    omega: Annotated[float, Field(gt=0, le=MAX_OMEGA)] | Literal["paper", "graspgrid-v1"] = Field(
        OMEGA_PAPER, description="ρ's weight ω [rad/m], or a reading's name ('paper', the default; 'graspgrid-v1')"
    )
    chunk_samples: int = Field(1000, ge=1, le=100_000, description="grasps per chunk (one Ray task)")
    missed_k: int = Field(20, ge=0, le=10_000, description="how many farthest ('missed') reference grasps to list")
    checkpoints: int = Field(12, ge=1, le=100, description="log-spaced checkpoints of the curves")

    @model_validator(mode="after")
    def _eps_in_rad(self) -> BenchmarkRequest:
        omega = omega_value(self.omega)

        def rad(where: str, e) -> float:
            try:
                v = parse_eps(e, omega)
            except SpecError as err:
                raise ValueError(f"{where}: {err}") from None
            if not 0 <= v < 10:
                raise ValueError(f"{where}: every ε must be in [0, 10) rad, got {e!r} = {v:.6g} rad")
            return v

        if self.eps is not None:
            self.eps = [rad(f"eps[{i}]", e) for i, e in enumerate(self.eps)]
        if self.robust is not None:
            self.robust.eps = rad("robust.eps", self.robust.eps)
        return self


class BenchmarkStatus(Strict):
    benchmark_id: str
    state: JobState
    reference_job_id: str
    grasp_set: str
    name: str
    object_id: str
    spec: dict[str, Any]
    cancel_requested: bool
    created_at: float
    started_at: float | None
    finished_at: float | None
    chunks: ChunkCounts
    grasps: dict[str, int] = Field(description="total, checked, feasible, simulated, succeeded so far")
    result: dict[str, Any] | None = Field(description="final figures once succeeded")
    links: dict[str, str]
    error: str | None
    errors: list[ChunkError]


class BenchmarkList(Strict):
    benchmarks: list[BenchmarkStatus]
    limit: int
    offset: int


def benchmark_status(ledger: Ledger, job: JobRow, committed: list[dict] | None = None) -> BenchmarkStatus:
    spec = BenchmarkJobSpec.from_dict(job.spec)
    committed = ledger.committed(job.job_id) if committed is None else committed
    final = next((m for m in committed if m.get("kind") == "final"), None)
    links = {"status": f"/v1/benchmarks/{job.job_id}", "job": f"/v1/jobs/{job.job_id}"}
    if final is not None:
        links.update({k: f"/v1/benchmarks/{job.job_id}/{k}" for k in FILES})
    return BenchmarkStatus(
        benchmark_id=job.job_id,
        state=job.state,
        reference_job_id=spec.reference_job_id,
        grasp_set=spec.benchmark.grasp_set,
        name=spec.benchmark.name,
        object_id=job.object_id,
        spec=job.spec,
        cancel_requested=job.cancel_requested,
        created_at=job.created_at,
        started_at=job.started_at,
        finished_at=job.finished_at,
        chunks={"total": job.num_chunks, "done": job.chunks_done, "failed": job.chunks_failed},
        grasps={
            "total": spec.benchmark.grasps,
            "checked": job.rows,
            "feasible": job.feasible,
            "simulated": job.simulated,
            "succeeded": job.sim_succeeded,
        },
        result=final["summary"] if final is not None else None,
        links=links,
        error=job.error,
        errors=[e.as_dict() for e in ledger.job_errors(job.job_id)],
    )


def _benchmark_or_404(ledger: Ledger, bid: str) -> JobRow:
    job = ledger.get_job(bid)
    if job is None or job.kind != "benchmark":
        raise HTTPException(404, f"unknown benchmark {bid!r}")
    return job


@router.post(
    "",
    response_model=BenchmarkStatus,
    status_code=201,
    responses={
        200: {"description": "an earlier submission with this Idempotency-Key"},
        404: {"description": "unknown reference job or grasp set"},
        409: {"description": "reference job not finished yet, or Idempotency-Key reused"},
        422: {"description": "a bad field, or a grasp set converted for another gripper than the reference's (reason given)"},
        429: {"description": "GRASPGRID_MAX_ACTIVE_JOBS jobs queued or running, or every CPU slot busy (see Retry-After)"},
    },
)
async def create_benchmark(
    req: BenchmarkRequest,
    response: Response,
    ledger: LedgerDep,
    store: StoreDep,
    scheduler: SchedulerDep,
    settings: SettingsDep,
    cpu: CpuSlotsDep,
    idempotency_key: IdempotencyKey = None,
) -> BenchmarkStatus:
    """Check every grasp of the set with the reference's gripper, simulate the feasible ones, score the set."""

    def submit():
        request = req.model_dump(exclude={"reference_job", "grasp_set"}, exclude_unset=False)
        if req.robust is not None:
            request["robust"] = req.robust.model_dump()
        job, created = submit_benchmark(
            ledger, store, req.reference_job, req.grasp_set, request, idempotency_key=idempotency_key, max_active=settings.max_active_jobs
        )
        return benchmark_status(ledger, job), created

    status, created = await cpu.run(submit)
    if created:
        scheduler.wake()
    else:
        response.status_code = 200
    return status


@router.get("", response_model=BenchmarkList)
def list_benchmarks(
    ledger: LedgerDep,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    offset: Annotated[int, Query(ge=0, le=10**9)] = 0,
    reference_job: Annotated[str | None, Query(pattern=JOB_ID, description="only this reference's benchmarks")] = None,
) -> BenchmarkList:
    """A page of benchmarks, newest first (of one reference job with ``reference_job``)."""
    jobs = ledger.list_jobs(limit=10**6 if reference_job else limit, offset=0 if reference_job else offset, kind="benchmark")
    if reference_job:
        jobs = [j for j in jobs if j.spec.get("reference_job_id") == reference_job][offset : offset + limit]
    committed = ledger.committed_by_job([j.job_id for j in jobs])
    return BenchmarkList(benchmarks=[benchmark_status(ledger, j, committed[j.job_id]) for j in jobs], limit=limit, offset=offset)


@router.get("/{benchmark_id}", response_model=BenchmarkStatus, responses=NOT_FOUND)
def get_benchmark(benchmark_id: BenchId, ledger: LedgerDep) -> BenchmarkStatus:
    return benchmark_status(ledger, _benchmark_or_404(ledger, benchmark_id))


async def _result_file(ledger: Ledger, store, bid: str, what: str) -> Response:
    job = _benchmark_or_404(ledger, bid)
    name, media = FILES[what]
    if job.state != "succeeded":
        raise HTTPException(404, f"benchmark {bid} is {job.state}: its {name} exists once it has succeeded")
    try:
        data = await run_in_threadpool(store.read_eval_file, bid, name)
    except FileNotFoundError:
        raise HTTPException(404, f"benchmark {bid} has no {name}") from None
    return Response(data, media_type=media, headers={"Content-Disposition": f'inline; filename="{name}"'})


@router.get("/{benchmark_id}/score", response_class=Response, responses={200: {"content": {"application/json": {}}}, **NOT_FOUND})
async def benchmark_score(benchmark_id: BenchId, ledger: LedgerDep, store: StoreDep) -> Response:
    """score.json: precision, feasible share, cov1 per ε, cov2, cov3, robust coverage, curves, top-k, missed grasps."""
    return await _result_file(ledger, store, benchmark_id, "score")


@router.get("/{benchmark_id}/plot", response_class=Response, responses={200: {"content": {"image/png": {}}}, **NOT_FOUND})
async def benchmark_plot(benchmark_id: BenchId, ledger: LedgerDep, store: StoreDep) -> Response:
    return await _result_file(ledger, store, benchmark_id, "plot")


@router.get(
    "/{benchmark_id}/grasps",
    responses={200: {"content": {"application/json": {}}, "description": "viewer payload (as /v1/jobs/{id}/grasps)"}, **NOT_FOUND},
)
async def benchmark_grasps(
    benchmark_id: BenchId,
    ledger: LedgerDep,
    store: StoreDep,
    limit: Annotated[int, Query(ge=0, le=20_000, description="most grasps to return (a deterministic subsample)")] = 2000,
    which: Annotated[Literal["missed", "grasps"], Query(description="missed reference grasps, or the set's grasps")] = "missed",
) -> Response:
    """For the 3D view: the reference grasps farthest from the set (label ``missed``), or the set's grasps labelled
    success / failure (simulated) / unsimulated (infeasible: in collision or nothing between the fingers)."""
    job = _benchmark_or_404(ledger, benchmark_id)
    if which == "missed" and job.state != "succeeded":
        raise HTTPException(404, f"benchmark {benchmark_id} is {job.state}: its missed grasps exist once it has succeeded")

    def build() -> bytes:
        import io
        import json

        import numpy as np
        import pyarrow.dataset as ds
        import pyarrow.parquet as pq

        from graspgrid.io import viewer

        if which == "missed":
            table = pq.read_table(io.BytesIO(store.read_eval_file(benchmark_id, "missed.parquet")))
            payload = viewer.table_payload(table, max_n=limit, default="missed")
        else:
            committed = ledger.committed(benchmark_id)
            paths = [store.dataset_dir(benchmark_id) + "/" + m["relpath"] for m in committed if m.get("kind") != "final"]
            if paths:
                payload = viewer.dataset_payload(ds.dataset(paths, filesystem=store.fs, format="parquet"), max_n=limit)
            else:
                payload = viewer.grasp_payload(np.zeros((0, 3)), np.zeros((0, 4)), np.zeros(0, np.uint8))
        return json.dumps(payload, separators=(",", ":")).encode()

    try:
        return Response(await run_in_threadpool(build), media_type="application/json")
    except FileNotFoundError:
        raise HTTPException(404, f"benchmark {benchmark_id} has no missed.parquet") from None


@router.get(
    "/{benchmark_id}/missed", response_class=Response, responses={200: {"content": {"application/vnd.apache.parquet": {}}}, **NOT_FOUND}
)
async def benchmark_missed(benchmark_id: BenchId, ledger: LedgerDep, store: StoreDep) -> Response:
    return await _result_file(ledger, store, benchmark_id, "missed")

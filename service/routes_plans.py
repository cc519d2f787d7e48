"""``/v1/plans``: the size of a job before it is submitted.

``POST /v1/plans`` takes the body of ``POST /v1/jobs`` and answers what that job would be —
its poses and chunks, exactly, and whether it needs ``"confirm": true`` — without queueing
anything. An estimate (``budget_s`` > 0) is remembered for the hour (:mod:`service.cost_memo`): submitting
that spec then needs ``confirm`` when the estimate is over GRASPGRID_CONFIRM_CPU_HOURS. With ``?budget_s=S`` (at most GRASPGRID_MAX_PLAN_BUDGET_S) it also samples the grid for
S CPU-seconds (:mod:`graspgrid.planner`): feasible and held poses with 95 % intervals, CPU-seconds
per phase, result bytes and wall times. Limits are checked the same way as at submission (the arithmetic bound first, so an
absurd grid is refused in microseconds) and the counting runs under the CPU slots.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query

from graspgrid.errors import SpecError
from graspgrid.job_spec import GridJobSpec
from scheduler.jobs import UnknownObjectError, grid_size

from .cost_memo import estimated_cpu_hours
from .deps import Authorized, CostMemoDep, CpuSlotsDep, GrippersDep, LedgerDep, SettingsDep, StoreDep
from .models import JobRequest, PlanEstimate, PlanInfo
from .routes_jobs import job_spec

router = APIRouter(prefix="/v1/plans", tags=["jobs"], dependencies=[Authorized])


@router.post(
    "",
    response_model=PlanInfo,
    responses={
        404: {"description": "unknown object"},
        422: {"description": "spec out of bounds, or a grid over GRASPGRID_MAX_JOB_POSES (reason given)"},
        429: {"description": "every CPU slot stayed busy (see Retry-After)"},
    },
)
async def plan_job(
    req: JobRequest,
    ledger: LedgerDep,
    store: StoreDep,
    settings: SettingsDep,
    cpu: CpuSlotsDep,
    grippers: GrippersDep,
    costs: CostMemoDep,
    budget_s: Annotated[float, Query(ge=0, le=600, description="CPU-seconds to sample the grid for estimates (0: exact size only)")] = 0.0,
) -> PlanInfo:
    """What `POST /v1/jobs` with this body would start: poses and chunks (exact), and whether it needs `confirm`."""

    if budget_s > settings.max_plan_budget_s:
        raise SpecError(
            f"budget_s: at most {settings.max_plan_budget_s:g} CPU-seconds here (GRASPGRID_MAX_PLAN_BUDGET_S), got {budget_s:g}"
        )

    def plan() -> tuple[GridJobSpec, int, int, dict | None]:  # on a worker thread, like a submission's planning
        spec = job_spec(req, grippers)  # the same 422s as a submission
        meta = ledger.get_object(req.object_id)
        if meta is None:
            raise UnknownObjectError(f"unknown object id {req.object_id!r}: upload the mesh first (POST /v1/objects)")
        poses, chunks = grid_size(meta["bounds"], spec.grid, settings.max_job_poses, grippers)  # limits first, at once
        estimate = None
        if budget_s > 0:
            from graspgrid.io.object_store import load_stored_object
            from graspgrid.planner import estimate_job

            estimate = estimate_job(load_stored_object(store, req.object_id), spec, budget_s=budget_s, grippers=grippers)
        return spec, poses, chunks, estimate

    spec, poses, chunks, estimate = await cpu.run(plan)
    cpu_hours = None
    if estimate is not None:
        cpu_hours = estimated_cpu_hours(estimate)
        costs.put(spec.request_hash(), poses, cpu_hours)  # the submission of this spec is held to it
    grid = spec.grid
    return PlanInfo(
        object_id=req.object_id,
        grid_hash=grid.content_hash(),
        poses=poses,
        chunks=chunks,
        chunk_size=grid.chunk_size,
        confirm_required=poses > settings.confirm_poses or (cpu_hours is not None and cpu_hours > settings.confirm_cpu_hours),
        confirm_poses=settings.confirm_poses,
        confirm_cpu_hours=settings.confirm_cpu_hours,
        estimated_cpu_hours=None if cpu_hours is None else float(f"{cpu_hours:.4g}"),  # 4 significant digits
        max_job_poses=settings.max_job_poses,
        estimate=None if estimate is None else PlanEstimate(**{k: estimate[k] for k in PlanEstimate.model_fields if k in estimate}),
    )

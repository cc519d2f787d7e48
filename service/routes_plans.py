"""``/v1/plans``: the size of a job before it is submitted.

``POST /v1/plans`` takes the body of ``POST /v1/jobs`` and answers what that job would be —
its poses and chunks, exactly, and whether it needs ``"confirm": true`` — without queueing
anything. Limits are checked the same way as at submission (the arithmetic bound first, so an
absurd grid is refused in microseconds) and the counting runs under the CPU slots.
"""

from __future__ import annotations

from fastapi import APIRouter

from graspgrid.job_spec import GridJobSpec
from scheduler.jobs import UnknownObjectError, grid_size

from .deps import Authorized, CpuSlotsDep, GrippersDep, LedgerDep, SettingsDep
from .models import JobRequest, PlanInfo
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
async def plan_job(req: JobRequest, ledger: LedgerDep, settings: SettingsDep, cpu: CpuSlotsDep, grippers: GrippersDep) -> PlanInfo:
    """What `POST /v1/jobs` with this body would start: poses and chunks (exact), and whether it needs `confirm`."""

    def plan() -> tuple[GridJobSpec, int, int]:  # on a worker thread, like a submission's planning
        spec = job_spec(req, grippers)  # the same 422s as a submission
        meta = ledger.get_object(req.object_id)
        if meta is None:
            raise UnknownObjectError(f"unknown object id {req.object_id!r}: upload the mesh first (POST /v1/objects)")
        return (spec, *grid_size(meta["bounds"], spec.grid, settings.max_job_poses, grippers))

    spec, poses, chunks = await cpu.run(plan)
    grid = spec.grid
    return PlanInfo(
        object_id=req.object_id,
        grid_hash=grid.content_hash(),
        poses=poses,
        chunks=chunks,
        chunk_size=grid.chunk_size,
        confirm_required=poses > settings.confirm_poses,
        confirm_poses=settings.confirm_poses,
        max_job_poses=settings.max_job_poses,
    )

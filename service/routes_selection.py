"""``POST /v1/jobs/{id}/selection``: k diverse, robust grasps of a finished job for a real robot.

The work (:mod:`graspgrid.scoring.selection`: robust set, farthest-point spread under ρ, the support
plane, the k survivors) runs on a worker thread under the controller's CPU slots, never on
the event loop. ``format=json`` (default) answers the chosen grasps and the figures;
``acronym`` / ``parquet`` / ``png`` send that file of the selection as a download. Unknown
job 404, job queued or running 409 (``Retry-After``), bad selection or a job without
simulation labels 422 (the reason named).
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path as FsPath
from typing import Annotated, Literal

from fastapi import APIRouter, HTTPException, Path, Query
from fastapi.responses import FileResponse
from pydantic import Field
from starlette.background import BackgroundTask

from graspgrid.errors import SpecError
from graspgrid.scoring.metrics import MAX_OMEGA, OMEGA_PAPER
from graspgrid.scoring.selection import ACRONYM_FILE, MAX_SELECT, PLOT_FILE, POSES_FILE
from scheduler.ledger_rows import JobRow

from .deps import Authorized, CpuSlotsDep, GrippersDep, LedgerDep, StoreDep
from .models import Strict

router = APIRouter(prefix="/v1/jobs", tags=["jobs"], dependencies=[Authorized])
FILES = {
    "acronym": (ACRONYM_FILE, "application/x-hdf5"),
    "parquet": (POSES_FILE, "application/vnd.apache.parquet"),
    "png": (PLOT_FILE, "image/png"),
}


class SelectionRequest(Strict):
    robust_eps: float = Field(ge=0, le=10, description="robustness radius ε of robust_ε(g) [rad of ρ, under omega]")
    gamma: float = Field(0.5, ge=0, le=1, description="robust set threshold γ: robust_ε(r) ≥ γ")
    n: int = Field(100, ge=1, le=MAX_SELECT, description="robust grasps spread by farthest-point sampling under ρ")
    k: int = Field(5, ge=1, le=MAX_SELECT, description="grasps chosen from the spread ones that clear the support")
    support: str = Field(
        "stable-pose",
        max_length=32,
        description="stable-pose: the object rests on z = 0 in its most probable stable pose and "
        "grasps whose gripper reaches below are removed; none: no support",
    )
    omega: Annotated[float, Field(gt=0, le=MAX_OMEGA)] | Literal["paper", "graspgrid-v1"] = Field(
        OMEGA_PAPER, description="ρ's weight ω [rad/m], or 'paper' (default, π/360 rad per mm) / 'graspgrid-v1' (π/180 rad per mm)"
    )


class SelectedGrasp(Strict):
    rank: int
    grasp_id: int
    position: list[float] = Field(description="hand position in the object frame [m]")
    quat: list[float] = Field(description="hand orientation (w, x, y, z), ACRONYM hand frame")
    robustness: float = Field(description="robust_ε of the grasp")
    rho_to_nearest_chosen: float | None = Field(description="ρ to the nearest other chosen grasp [rad]")


class SelectionResult(Strict):
    job_id: str
    selection: dict = Field(description="the selection spec (robust_eps [rad], gamma, n, k, support, omega [rad/m])")
    references: int = Field(description="successful grasps of the job")
    robust_set: int
    spread: int = Field(description="robust grasps spread by farthest-point sampling")
    spread_colliding: int = Field(description="of which the support plane removed")
    chosen: int
    min_pairwise_rho: float | None = Field(description="smallest ρ between two chosen grasps [rad]")
    rest_pose: list[list[float]] | None = Field(description="object frame -> resting frame (4x4); the plane is z = 0")
    rest_probability: float | None
    grasps: list[SelectedGrasp]


def _select(tmpdir: str, store, grippers, job: JobRow, committed: list[dict], req: SelectionRequest) -> dict:
    """The selection of ``job`` (its ledger row and ``committed`` chunk entries), written into ``tmpdir``."""
    import numpy as np
    import pyarrow.parquet as pq

    from graspgrid.geometry.grid import GridSpec
    from graspgrid.io.object_store import load_stored_object
    from graspgrid.scoring.selection import SelectionSpec, job_grasps, manifest_chunks, select_grasps, write_selection

    spec = SelectionSpec(robust_eps=req.robust_eps, gamma=req.gamma, n=req.n, k=req.k, support=req.support, omega=req.omega)
    job_spec, job_id = job.spec, job.job_id
    if job_spec.get("simulation") is None:
        raise SpecError(f"job {job_id} was not simulated: grasp selection needs its simulation labels")
    grasps = job_grasps(manifest_chunks({"chunks": committed}, lambda relpath: store.read_chunk_bytes(job_id, relpath)), f"job {job_id}")
    obj = load_stored_object(store, job_spec["object_id"])
    gripper = GridSpec.from_dict(job_spec["grid"]).gripper_description(grippers)
    sel = select_grasps(grasps, obj.mesh, gripper, spec)
    paths = write_selection(
        tmpdir, sel, grasps, obj, gripper, simulation_spec=job_spec["simulation"], grid_spec=job_spec["grid"], job_id=job_id
    )
    t = pq.read_table(paths["poses"])
    P = np.stack([t.column(f"position_{c}").to_numpy() for c in "xyz"], axis=1)
    Q = np.stack([t.column(f"quat_{c}").to_numpy() for c in "wxyz"], axis=1)
    near = t.column("rho_to_nearest_chosen").to_numpy()
    rows = [
        {
            "rank": int(r),
            "grasp_id": int(g),
            "position": P[i].tolist(),
            "quat": Q[i].tolist(),
            "robustness": float(rb),
            "rho_to_nearest_chosen": None if np.isnan(d) else float(d),
        }
        for i, (r, g, rb, d) in enumerate(
            zip(t.column("rank").to_pylist(), t.column("grasp_id").to_pylist(), t.column("robustness").to_pylist(), near)
        )
    ]
    return {"job_id": job_id, **sel.summary(), "grasps": rows}


@router.post(
    "/{job_id}/selection",
    response_model=SelectionResult,
    responses={  # a file response skips the model
        200: {
            "content": {media: {} for _, media in FILES.values()},
            "description": "the chosen grasps (json), or one file of the selection",
        },
        404: {"description": "unknown job"},
        409: {"description": "the job has not finished"},
        422: {
            "description": "bad selection, an empty robust set, too few grasps clear the support, or a job "
            "without simulation labels (reason given)"
        },
        429: {"description": "every CPU slot busy (see Retry-After)"},
    },
)
async def select_job_grasps(
    job_id: Annotated[str, Path(max_length=64, description="job id (32 hex digits)")],
    req: SelectionRequest,
    ledger: LedgerDep,
    store: StoreDep,
    grippers: GrippersDep,
    cpu: CpuSlotsDep,
    format: Annotated[
        Literal["json", "acronym", "parquet", "png"],
        Query(description="json (default): the chosen grasps; acronym (.h5), parquet, png: that file"),
    ] = "json",
) -> SelectionResult | FileResponse:
    """Choose k diverse robust grasps of a finished, simulated job (the paper's real-robot selection)."""
    job = ledger.get_job(job_id)
    if job is None or job.kind != "grid":  # an evaluation's or a benchmark's chunks are not a grid's
        raise HTTPException(404, f"unknown job {job_id!r}" if job is None else f"{job_id} is not a grid job (kind {job.kind})")
    if job.state in ("queued", "running"):
        raise HTTPException(409, f"job {job_id} is {job.state}: select grasps when it has finished", headers={"Retry-After": "30"})
    committed = ledger.committed(job_id)
    tmpdir = tempfile.mkdtemp(prefix="graspgrid-select-")
    try:
        result = await cpu.run(_select, tmpdir, store, grippers, job, committed, req)
    except BaseException:
        shutil.rmtree(tmpdir, ignore_errors=True)
        raise
    if format == "json":
        shutil.rmtree(tmpdir, ignore_errors=True)
        return SelectionResult(**result)
    name, media = FILES[format]
    return FileResponse(
        FsPath(tmpdir) / name,
        media_type=media,
        filename=f"{job_id}-{name}",
        background=BackgroundTask(shutil.rmtree, tmpdir, ignore_errors=True),
    )

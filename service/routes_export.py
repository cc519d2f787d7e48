"""``GET /v1/jobs/{id}/export``: a finished job's grasps as one ACRONYM h5, GraspGen JSON or npz file.

The file (:mod:`graspgrid.io.export`) is written to a private temporary directory on a worker
thread (never on the event loop; at most :data:`MAX_CONCURRENT_EXPORTS` at once), then
sent as a download and deleted. Unknown job 404, job still queued or running 409 (with
``Retry-After``), a bad format or selection 422.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path as FsPath
from typing import Annotated, Literal

import anyio
import anyio.to_thread
from fastapi import APIRouter, HTTPException, Path, Query
from fastapi.responses import FileResponse
from starlette.background import BackgroundTask

from graspgrid.io.export import FORMATS, MEDIA_TYPES, ExportObject, ExportOptions, chunk_dataset, export_grasps
from graspgrid.io.object_store import load_stored_object
from scheduler.ledger_rows import JobRow

from .deps import Authorized, GrippersDep, LedgerDep, StoreDep

router = APIRouter(prefix="/v1/jobs", tags=["jobs"], dependencies=[Authorized])
MAX_CONCURRENT_EXPORTS = 2
_limiter: anyio.CapacityLimiter | None = None  # made on the serving event loop, at first use


def _export_to(tmpdir: str, store, grippers, job: JobRow, committed: list[dict], fmt: str, options: ExportOptions) -> FsPath:
    """Write the export of ``job`` (its ledger row and ``committed`` chunk entries) into ``tmpdir``, on a
    worker thread; returns the file."""
    spec = job.spec
    obj = ExportObject.from_object(load_stored_object(store, spec["object_id"]), spec.get("simulation"))
    base = store.dataset_dir(job.job_id)
    dataset = chunk_dataset(store.fs, [f"{base}/{c['relpath']}" for c in committed])
    out = FsPath(tmpdir) / f"{job.job_id}{FORMATS[fmt]}"
    export_grasps(
        dataset,
        fmt,
        out,
        obj,
        simulation_spec=spec.get("simulation"),
        grid_spec=spec["grid"],
        job_id=job.job_id,
        options=options,
        grippers=grippers,
    )
    return out


@router.get(
    "/{job_id}/export",
    response_class=FileResponse,
    responses={
        200: {"content": {t: {} for t in MEDIA_TYPES.values()}, "description": "the export file"},
        404: {"description": "unknown job"},
        409: {"description": "the job has not finished"},
        422: {"description": "bad format or selection (reason given)"},
    },
)
async def export_job(
    job_id: Annotated[str, Path(max_length=64, description="job id (32 hex digits)")],
    ledger: LedgerDep,
    store: StoreDep,
    grippers: GrippersDep,
    format: Annotated[Literal["acronym", "graspgen", "npz"], Query(description="acronym (.h5), graspgen (.json), npz")],
    successes_only: Annotated[bool, Query(description="only grasps held through shaking")] = False,
    include_unsimulated: Annotated[bool, Query(description="also feasible poses never simulated (label -1)")] = False,
    max: Annotated[int | None, Query(ge=1, le=10**12, description="at most this many grasps, drawn by seed")] = None,
    seed: Annotated[int, Query(ge=0, le=2**63 - 1, description="seed of the max subsample")] = 0,
    flex_alias: Annotated[bool, Query(description="ACRONYM: also link the labels as grasps/qualities/flex")] = True,
) -> FileResponse:
    """Download the job's grasps in one file (formats and fields: graspgrid.io.export); the file is built on request."""
    global _limiter
    job = ledger.get_job(job_id)
    if job is None or job.kind != "grid":  # an evaluation's or a benchmark's chunks are not a grid's
        raise HTTPException(404, f"unknown job {job_id!r}" if job is None else f"{job_id} is not a grid job (kind {job.kind})")
    if job.state in ("queued", "running"):
        raise HTTPException(409, f"job {job_id} is {job.state}: export it when it has finished", headers={"Retry-After": "30"})
    options = ExportOptions(
        successes_only=successes_only, include_unsimulated=include_unsimulated, max_grasps=max, seed=seed, flex_alias=flex_alias
    )
    committed = ledger.committed(job_id)
    tmpdir = tempfile.mkdtemp(prefix="graspgrid-export-")
    try:
        if _limiter is None:
            _limiter = anyio.CapacityLimiter(MAX_CONCURRENT_EXPORTS)
        path = await anyio.to_thread.run_sync(_export_to, tmpdir, store, grippers, job, committed, format, options, limiter=_limiter)
    except BaseException:
        shutil.rmtree(tmpdir, ignore_errors=True)
        raise
    name = f"{job_id}{'-successes' if successes_only else ''}{f'-max{max}-seed{seed}' if max else ''}{FORMATS[format]}"
    return FileResponse(
        path,
        media_type=MEDIA_TYPES[format],
        filename=name,
        headers={"X-Graspgrid-Job-State": job.state},
        background=BackgroundTask(shutil.rmtree, tmpdir, ignore_errors=True),
    )

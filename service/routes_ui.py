"""The dashboard at ``/ui`` and the read-only viewer data routes it draws from.

``/ui/`` serves a static single-page app (``service/ui/``: HTML, JS modules, CSS, vendored
three.js). The shell is public and holds no data: every data call it makes goes to the ``/v1``
API with ``Authorization: Bearer <token>``, the token kept in the browser's sessionStorage.
UI responses carry a strict Content-Security-Policy (no inline scripts, no third-party
origins, not frameable) and ``X-Content-Type-Options: nosniff``.

Viewer data (bearer token required, like every ``/v1`` route; payloads as
:mod:`graspgrid.io.viewer` describes them):

* ``GET /v1/objects/{id}/mesh`` — the object's processed geometry as JSON (vertices [m], faces); with
  ``?format=stl|obj|glb|ply`` the same solid as a mesh file to download (metres; trimesh writes it).
* ``GET /v1/simulation/default`` — the default simulation spec (what a job that names none runs), so
  the job page can say whether a job's spec is the default and show only what differs.
* ``GET /v1/jobs/{id}/grasps?limit=&successes_only=`` — the committed chunks' grasps: counts over
  all of them, positions [m] and quaternions (w, x, y, z) of a deterministic subsample of ``limit``.
* ``GET /v1/evaluations/{id}/grasps?which=missed|samples`` — an evaluation's missed reference
  grasps, or its simulated samples.
"""

from __future__ import annotations

import io
import json
import re
from pathlib import Path
from threading import Lock
from typing import Annotated, Literal

from cachetools import LRUCache, cached
from cachetools.keys import hashkey
from fastapi import APIRouter, FastAPI, HTTPException, Query
from fastapi import Path as PathParam
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import PlainTextResponse, Response
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, Field
from starlette.exceptions import HTTPException as StarletteHTTPException

from graspgrid.io import viewer
from graspgrid.io.results_store import ResultsStore
from scheduler.ledger import Ledger

from .deps import Authorized, LedgerDep, StoreDep

UI_DIR = Path(__file__).resolve().parent / "ui"
CONTENT_SECURITY_POLICY = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' blob: data:; connect-src 'self'; "
    "object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'"
)
SECURITY_HEADERS = {
    "Content-Security-Policy": CONTENT_SECURITY_POLICY,
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "Cache-Control": "no-cache",  # revalidate (ETag) so an upgraded controller serves its own UI
}
MAX_GRASPS = 20_000  # markers per response: ~1 MB of JSON
MESH_FILES = {"stl": "model/stl", "obj": "model/obj", "glb": "model/gltf-binary", "ply": "application/octet-stream"}

router = APIRouter(prefix="/v1", tags=["viewer"], dependencies=[Authorized])


class MeshGeometry(BaseModel):
    object_id: str
    vertices: list[float] = Field(description="x0, y0, z0, x1, ... [m] in the object frame")
    faces: list[int] = Field(description="triangle vertex indices i0, j0, k0, ...")
    bounds: list[list[float]] = Field(description="[[xmin, ymin, zmin], [xmax, ymax, zmax]] [m]")


class GraspSet(BaseModel):
    total: int = Field(description="grasps in the whole set")
    shown: int = Field(description="grasps in the arrays (a deterministic subsample of at most `limit`)")
    counts: dict[str, int] = Field(description="grasps per label in the whole set")
    label_names: list[str]
    colors: list[str] = Field(description="marker colour per label (#rrggbb)")
    positions: list[float] = Field(description="hand origins x, y, z, ... [m] in the object frame")
    quaternions: list[float] = Field(description="hand orientations w, x, y, z, ...")
    labels: list[int] = Field(description="index into label_names per shown grasp")
    marker_segments: list[float] = Field(description="the gripper marker's line segments, point pairs [m], hand frame")


def _json(payload: dict) -> Response:
    # The payload is built from numpy arrays already checked by the core; skip re-validating 10^5 floats.
    return Response(json.dumps(payload, separators=(",", ":")), media_type="application/json")


# Mesh payloads by (store URI, object id), the 16 most recently used: objects are immutable (content-hash ids), so
# entries never go stale. The lock guards the cache only: a payload is built outside it.
@cached(LRUCache(maxsize=16), key=lambda store, object_id: hashkey(store.uri, object_id), lock=Lock())
def _mesh_payload(store: ResultsStore, object_id: str) -> dict:
    import trimesh

    mesh: trimesh.Trimesh = trimesh.load(io.BytesIO(store.get_object(object_id)), file_type="ply", process=False, force="mesh")  # type: ignore[assignment]
    return {"object_id": object_id, **viewer.mesh_payload(mesh.vertices, mesh.faces)}


def _committed_dataset(ledger: Ledger, store: ResultsStore, job_id: str, *, samples_only: bool = False):
    """The job's committed chunk files as one ``pyarrow.dataset`` (None if none): exactly what the ledger counts."""
    import pyarrow.dataset as ds

    entries = [m for m in ledger.committed(job_id) if m.get("relpath") and not (samples_only and m.get("kind") == "final")]
    if not entries:
        return None
    paths = [store.dataset_dir(job_id) + "/" + m["relpath"] for m in entries]
    return ds.dataset(paths, filesystem=store.fs, format="parquet")


def _empty_grasps() -> dict:
    import numpy as np

    return viewer.grasp_payload(np.zeros((0, 3)), np.zeros((0, 4)), np.zeros(0, np.uint8))


ObjectId = Annotated[str, PathParam(max_length=64, description="object id (16 hex digits)")]
JobId = Annotated[str, PathParam(max_length=64, description="job id (32 hex digits)")]
Limit = Annotated[int, Query(ge=0, le=MAX_GRASPS, description="most grasps to return (a deterministic subsample)")]


def _mesh_file(store: ResultsStore, object_id: str, fmt: str) -> bytes:
    """The stored solid as a ``fmt`` file: the PLY as stored, or trimesh's STL (binary) / OBJ / GLB of it."""
    import trimesh

    data = store.get_object(object_id)
    if fmt == "ply":
        return data
    mesh: trimesh.Trimesh = trimesh.load(io.BytesIO(data), file_type="ply", process=False, force="mesh")  # type: ignore[assignment]
    out = mesh.export(file_type=fmt)
    return out.encode() if isinstance(out, str) else bytes(out)


@router.get(
    "/objects/{object_id}/mesh",
    response_model=MeshGeometry,
    tags=["objects"],
    responses={
        200: {"content": {t: {} for t in MESH_FILES.values()}, "description": "JSON geometry, or with ?format= the mesh file"},
        404: {"description": "unknown object"},
        422: {"description": "unknown format"},
    },
)
async def object_mesh(
    object_id: ObjectId,
    ledger: LedgerDep,
    store: StoreDep,
    format: Annotated[
        Literal["stl", "obj", "glb", "ply"] | None,
        Query(description="download the solid as this mesh file (metres); omitted: JSON vertices and faces for viewers"),
    ] = None,
) -> Response:
    """The object's processed geometry (the solid the filters and the simulation use): JSON for viewers, or a mesh file."""
    meta = ledger.get_object(object_id)
    if meta is None:
        raise HTTPException(404, f"unknown object {object_id!r}")
    if format is None:
        return _json(await run_in_threadpool(_mesh_payload, store, object_id))
    data = await run_in_threadpool(_mesh_file, store, object_id, format)
    stem = re.sub(r"[^A-Za-z0-9_.-]", "_", str(meta["name"]))[:64] or "object"
    return Response(
        data, media_type=MESH_FILES[format], headers={"Content-Disposition": f'attachment; filename="{stem}-{object_id}.{format}"'}
    )


@router.get("/simulation/default", tags=["jobs"])
def default_simulation() -> dict:
    """The default simulation spec (graspgrid.simulation.SimulationSpec fields, the default gripper's): what a job runs
    when its request names no simulation spec."""
    from graspgrid.simulation.spec import SimulationSpec

    return SimulationSpec().to_dict()


@router.get("/jobs/{job_id}/grasps", response_model=GraspSet, tags=["jobs"], responses={404: {"description": "unknown job"}})
async def job_grasps(
    job_id: JobId,
    ledger: LedgerDep,
    store: StoreDep,
    limit: Limit = viewer.DEFAULT_MAX,
    successes_only: Annotated[bool, Query(description="only grasps that held the object in simulation")] = True,
) -> Response:
    """Grasps of the job's committed chunks, labelled success / failure / unstable / unsimulated."""
    job = ledger.get_job(job_id)
    if job is None or job.kind != "grid":  # an evaluation's or a benchmark's grasps have routes of their own
        raise HTTPException(404, f"unknown job {job_id!r}")

    def build() -> dict:
        d = _committed_dataset(ledger, store, job_id)
        return _empty_grasps() if d is None else viewer.dataset_payload(d, max_n=limit, successes_only=successes_only)

    return _json(await run_in_threadpool(build))


@router.get(
    "/evaluations/{evaluation_id}/grasps",
    response_model=GraspSet,
    tags=["evaluations"],
    responses={404: {"description": "unknown evaluation, or its missed set is not written yet"}},
)
async def evaluation_grasps(
    evaluation_id: JobId,
    ledger: LedgerDep,
    store: StoreDep,
    limit: Limit = viewer.DEFAULT_MAX,
    which: Annotated[Literal["missed", "samples"], Query(description="missed reference grasps, or the samples")] = "missed",
) -> Response:
    """An evaluation's missed reference grasps (label ``missed``) or its samples (labelled by their simulation)."""
    job = ledger.get_job(evaluation_id)
    if job is None or job.kind != "evaluation":
        raise HTTPException(404, f"unknown evaluation {evaluation_id!r}")
    if which == "missed" and job.state != "succeeded":
        raise HTTPException(404, f"evaluation {evaluation_id} is {job.state}: its missed grasps exist once it has succeeded")

    def build() -> dict:
        if which == "samples":
            d = _committed_dataset(ledger, store, evaluation_id, samples_only=True)
            return _empty_grasps() if d is None else viewer.dataset_payload(d, max_n=limit)
        import pyarrow.parquet as pq

        try:
            table = pq.read_table(io.BytesIO(store.read_eval_file(evaluation_id, "missed.parquet")))
        except FileNotFoundError:
            raise HTTPException(404, f"evaluation {evaluation_id} has no missed.parquet") from None
        return viewer.table_payload(table, max_n=limit, default="missed")

    return _json(await run_in_threadpool(build))


class UIFiles(StaticFiles):
    """The dashboard's static files, each response with :data:`SECURITY_HEADERS`."""

    async def get_response(self, path: str, scope) -> Response:
        try:
            response = await super().get_response(path, scope)
        except StarletteHTTPException as e:  # a missing file: the 404 carries the headers too
            response = PlainTextResponse(str(e.detail), status_code=e.status_code)
        response.headers.update(SECURITY_HEADERS)
        return response


def install(app: FastAPI) -> None:
    """Add the viewer data routes and mount the dashboard at ``/ui``."""
    app.include_router(router)
    app.mount("/ui", UIFiles(directory=UI_DIR, html=True), name="ui")

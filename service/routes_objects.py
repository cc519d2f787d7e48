"""``/v1/objects``: upload a mesh (raw body), list the uploaded objects (paged), get an object's metadata.

An object's ``name`` is its first upload's (ids are content hashes of the geometry: the same solid
uploaded again under another name keeps the first); the results store records it beside the
geometry, so exports name the object too. Its geometry as JSON or a mesh file:
``GET /v1/objects/{id}/mesh`` (:mod:`service.routes_ui`).
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, HTTPException, Path, Query, Request

from graspgrid.errors import EmptyMeshError
from graspgrid.objects.mesh import load_object
from scheduler.jobs import register_object

from .deps import Authorized, CpuSlotsDep, LedgerDep, StoreDep
from .models import OBJECT_ID, MeshFormat, ObjectInfo, ObjectList

router = APIRouter(prefix="/v1/objects", tags=["objects"], dependencies=[Authorized])

_MESH_BODY = {
    "requestBody": {
        "required": True,
        "description": "the mesh file's bytes (coordinates in metres unless `scale` is given)",
        "content": {"application/octet-stream": {"schema": {"type": "string", "format": "binary"}}},
    }
}


@router.post(
    "",
    status_code=201,
    response_model=ObjectInfo,
    openapi_extra=_MESH_BODY,
    responses={
        413: {"description": "body too large"},
        422: {"description": "not a usable mesh (reason given)"},
        429: {"description": "every CPU slot stayed busy (see Retry-After)"},
    },
)
async def upload_object(
    request: Request,
    ledger: LedgerDep,
    store: StoreDep,
    cpu: CpuSlotsDep,
    format: Annotated[MeshFormat, Query(description="mesh file format")],
    scale: Annotated[float | None, Query(gt=0, le=1000, description="multiply coordinates by this to get metres")] = None,
    name: Annotated[str | None, Query(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.-]+$")] = None,
) -> ObjectInfo:
    """Upload a mesh; it is repaired/validated into a closed solid and stored. Returns its content-hash id.

    The repair runs on a worker thread under the controller's CPU slots (GRASPGRID_MAX_CPU_REQUESTS): with
    every slot busy the upload waits up to GRASPGRID_CPU_WAIT_S, then gets 429.
    """
    body = await request.body()
    if not body:
        raise EmptyMeshError("the request body is empty: send the mesh file's bytes")
    meta = await cpu.run(_load_and_register, ledger, store, body, format, scale, name or "object")
    return _info(meta)


def _load_and_register(ledger, store, body: bytes, file_type: str, scale: float | None, name: str) -> dict:
    """Parse, repair and validate the mesh, store it and record it (CPU-heavy: on a worker thread)."""
    obj = load_object(body, file_type=file_type, scale=scale, name=name)
    return register_object(ledger, store, obj)


@router.get("", response_model=ObjectList)
def list_objects(
    ledger: LedgerDep,
    limit: Annotated[int, Query(ge=1, le=500, description="objects per page")] = 50,
    offset: Annotated[int, Query(ge=0, le=10**9, description="objects to skip (newest first)")] = 0,
) -> ObjectList:
    """The uploaded objects, newest first: id, name, bounds [m], volume [m^3]."""
    rows, total = ledger.list_objects(limit=limit, offset=offset)
    return ObjectList(objects=[_info(m) for m in rows], total=total, limit=limit, offset=offset)


def _info(meta: dict) -> ObjectInfo:
    return ObjectInfo(**{k: meta[k] for k in ObjectInfo.model_fields if k in meta})


@router.get("/{object_id}", response_model=ObjectInfo, responses={404: {"description": "unknown object"}})
def get_object(object_id: Annotated[str, Path(max_length=64)], ledger: LedgerDep) -> ObjectInfo:
    meta = ledger.get_object(object_id)
    if meta is None:
        raise HTTPException(404, f"unknown object {object_id!r}")
    return _info(meta)


__all__ = ["OBJECT_ID", "router"]
